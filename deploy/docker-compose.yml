# A distributed armprior run over plain TCP, for a private network you trust; the secure
# deployment (mutual TLS, passwords, access control, signed weights) is
# docker-compose.secure.yml. One router, one learner, one evaluator and N actors, each its
# own container on a private network. Build the image first (deploy/build-image.sh), then
#
#   docker-compose -f deploy/docker-compose.yml up --scale actor=4
#
# The run folder (metrics.csv, checkpoints, scorecards) lands in deploy/runs/. Override the
# run with environment variables: ARMPRIOR_RUN, ARMPRIOR_STEPS, ARMPRIOR_COSTS,
# ARMPRIOR_CONTROL, ARMPRIOR_ALGO (sac or planet; actors and the evaluator follow the
# learner's config).
version: "3.8"

x-role: &role
  image: armprior:latest
  depends_on: [router]
  restart: on-failure

services:
  router:
    image: armprior:latest
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    ports: ["127.0.0.1:7447:7447"]

  learner:
    <<: *role
    command:
      - learner
      - --connect=tcp/router:7447
      - --run=${ARMPRIOR_RUN:-compose}
      - --steps=${ARMPRIOR_STEPS:-100000}
      - --costs=${ARMPRIOR_COSTS:-}
      - --control=${ARMPRIOR_CONTROL:-torque}
      - --algo=${ARMPRIOR_ALGO:-sac}
      - --out=/runs/${ARMPRIOR_RUN:-compose}
      # `docker-compose stop` sends SIGTERM: the learner checkpoints and exits 0, and
      # `docker-compose start` (or `up`) continues the run from that checkpoint.
      - --auto-resume
    volumes: ["./runs:/runs"]
    # Time for the final checkpoint (replay included) before Docker sends SIGKILL.
    stop_grace_period: 60s
    # A crashed learner (non-zero exit) restarts and, with --auto-resume, continues from its
    # checkpoint; a finished or stopped one exits 0 and stays down.
    restart: on-failure

  evaluator:
    <<: *role
    command:
      - evaluator
      - --connect=tcp/router:7447
      - --run=${ARMPRIOR_RUN:-compose}
      - --out=/runs/${ARMPRIOR_RUN:-compose}
    volumes: ["./runs:/runs"]

  actor:
    <<: *role
    command:
      - actor
      - --connect=tcp/router:7447
      - --run=${ARMPRIOR_RUN:-compose}
