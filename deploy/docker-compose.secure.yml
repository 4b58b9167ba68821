# A distributed armprior run with Zenoh's own security: mutual TLS, a password per role, the
# router's access-control list (only the learner puts weights, only actors put transitions,
# ...) and weights and config signed by the learner. Make the credentials once, scoped to
# the run (deploy/secrets/RUN/ holds its roles' files and signing key; a second run gets its
# own with --run), then build and start:
#
#   armprior secure init deploy/secrets --mount /run/secrets --run secure
#   deploy/build-image.sh
#   docker-compose -f deploy/docker-compose.secure.yml up --scale actor=4
#
# Credentials made before armprior signed its config (a flat deploy/secrets/ with no RUN
# folder) are refused by every role with how to make new ones: rerun the init above with
# --force.
#
# Each service gets only its own files as compose secrets, under /run/secrets. Watch from the
# host with the watch credentials (the router's certificate names localhost; with --mount,
# secure init also writes watch.local.json5 and operator.local.json5 with the host's paths):
#
#   armprior watch --connect tls/localhost:7447 --zenoh-config deploy/secrets/RUN/watch.local.json5 --run RUN
#
# Environment: ARMPRIOR_RUN (a run secure init made credentials for), ARMPRIOR_STEPS, ARMPRIOR_COSTS, ARMPRIOR_CONTROL, ARMPRIOR_ALGO,
# as in docker-compose.yml (a PlaNet run's learner uses the learner credentials too).
version: "3.8"

x-role: &role
  image: armprior:latest
  depends_on: [router]
  restart: on-failure

services:
  router:
    image: armprior:latest
    command:
      - router
      - --listen=tls/0.0.0.0:7447
      - --zenoh-config=/run/secrets/router.json5
    ports: ["127.0.0.1:7447:7447"]
    secrets: [ca.pem, router.pem, router.key, users.txt, router.json5]

  learner:
    <<: *role
    command:
      - learner
      - --connect=tls/router:7447
      - --zenoh-config=/run/secrets/learner.json5
      - --run=${ARMPRIOR_RUN:-secure}
      - --steps=${ARMPRIOR_STEPS:-100000}
      - --costs=${ARMPRIOR_COSTS:-}
      - --control=${ARMPRIOR_CONTROL:-torque}
      - --algo=${ARMPRIOR_ALGO:-sac}
      - --out=/runs/${ARMPRIOR_RUN:-secure}
      - --auto-resume
    volumes: ["./runs:/runs"]
    stop_grace_period: 60s
    # A crashed learner restarts and resumes from its checkpoint (--auto-resume); a finished
    # or stopped one exits 0 and stays down.
    restart: on-failure
    secrets: [ca.pem, learner.pem, learner.key, learner.json5, weights.key]

  evaluator:
    <<: *role
    command:
      - evaluator
      - --connect=tls/router:7447
      - --zenoh-config=/run/secrets/evaluator.json5
      - --run=${ARMPRIOR_RUN:-secure}
      - --out=/runs/${ARMPRIOR_RUN:-secure}
    volumes: ["./runs:/runs"]
    secrets: [ca.pem, evaluator.pem, evaluator.key, evaluator.json5]

  actor:
    <<: *role
    command:
      - actor
      - --connect=tls/router:7447
      - --zenoh-config=/run/secrets/actor.json5
      - --run=${ARMPRIOR_RUN:-secure}
    secrets: [ca.pem, actor.pem, actor.key, actor.json5]

secrets:
  ca.pem: {file: ./secrets/ca.pem}
  users.txt: {file: ./secrets/users.txt}
  weights.key:
    file: ./secrets/${ARMPRIOR_RUN:-secure}/weights.key
  router.pem: {file: ./secrets/router.pem}
  router.key: {file: ./secrets/router.key}
  router.json5: {file: ./secrets/router.json5}
  learner.pem:
    file: ./secrets/${ARMPRIOR_RUN:-secure}/learner.pem
  learner.key:
    file: ./secrets/${ARMPRIOR_RUN:-secure}/learner.key
  learner.json5:
    file: ./secrets/${ARMPRIOR_RUN:-secure}/learner.json5
  evaluator.pem:
    file: ./secrets/${ARMPRIOR_RUN:-secure}/evaluator.pem
  evaluator.key:
    file: ./secrets/${ARMPRIOR_RUN:-secure}/evaluator.key
  evaluator.json5:
    file: ./secrets/${ARMPRIOR_RUN:-secure}/evaluator.json5
  actor.pem:
    file: ./secrets/${ARMPRIOR_RUN:-secure}/actor.pem
  actor.key:
    file: ./secrets/${ARMPRIOR_RUN:-secure}/actor.key
  actor.json5:
    file: ./secrets/${ARMPRIOR_RUN:-secure}/actor.json5
