"""Control steps per second of the armprior arm rebuilt in PyBullet and in MuJoCo.

The arm matches armprior's defaults (common/src/config.rs): links 0.40/0.35/0.25 m of
1.0/0.7/0.3 kg, uniform rods (inertia m l^2 / 12 about the centre, m r^2 / 2 about the axis,
r = 0.03 m), joint damping 1.5/0.75/0.25 N m s/rad, torque limits 6/3/1 N m, velocity limits
2.5/3/4 rad/s, control period 0.04 s held over 2 physics steps of 0.02 s, the same solver
iterations as armprior (argument 2, default 1), self-collision on, gravity off, home pose (0.35, 1.7, 0.6) rad, a reset every
75 control steps. Actions are uniform in [-1, 1]^3, drawn before timing starts.

Prints one JSON object per simulator and control mode.
"""
import json
import os
import sys
import tempfile
import time

import numpy as np

LENGTHS = [0.40, 0.35, 0.25]
MASSES = [1.0, 0.7, 0.3]
RADIUS = 0.03
DAMPING = [1.5, 0.75, 0.25]
TORQUE = np.array([6.0, 3.0, 1.0])
VELOCITY = np.array([2.5, 3.0, 4.0])
LIMITS = [(-np.pi, np.pi), (-2.6, 2.6), (-2.6, 2.6)]
HOME = [0.35, 1.7, 0.6]
CONTROL_PERIOD, SUBSTEPS, EPISODE = 0.04, 2, 75
ITERATIONS = int(sys.argv[2]) if len(sys.argv) > 2 else 1


def inertia(i):
    m, l = MASSES[i], LENGTHS[i]
    return m * RADIUS**2 / 2, m * l * l / 12, m * l * l / 12


def urdf():
    links = ['<link name="base"><inertial><mass value="0"/>'
             '<inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>']
    joints = []
    parent, offset = "base", 0.0
    for i, (l, m) in enumerate(zip(LENGTHS, MASSES)):
        ixx, iyy, izz = inertia(i)
        links.append(f"""
  <link name="link{i}">
    <inertial><origin xyz="{l / 2} 0 0"/><mass value="{m}"/>
      <inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="{l / 2} 0 0" rpy="0 1.5707963 0"/>
      <geometry><capsule radius="{RADIUS}" length="{l - 2 * RADIUS}"/></geometry></collision>
  </link>""")
        lo, hi = LIMITS[i]
        joints.append(f"""
  <joint name="joint{i}" type="revolute"><parent link="{parent}"/><child link="link{i}"/>
    <origin xyz="{offset} 0 0"/><axis xyz="0 0 1"/>
    <limit lower="{lo}" upper="{hi}" effort="{TORQUE[i]}" velocity="{VELOCITY[i]}"/>
    <dynamics damping="{DAMPING[i]}"/></joint>""")
        parent, offset = f"link{i}", l
    return '<?xml version="1.0"?>\n<robot name="arm">' + "".join(links + joints) + "\n</robot>\n"


def mjcf(control):
    body = ""
    for i in reversed(range(3)):
        l = LENGTHS[i]
        ixx, iyy, izz = inertia(i)
        pos = 0.0 if i == 0 else LENGTHS[i - 1]
        lo, hi = LIMITS[i]
        body = f"""
<body name="link{i}" pos="{pos} 0 0">
  <joint name="joint{i}" type="hinge" axis="0 0 1" damping="{DAMPING[i]}" limited="true" range="{lo} {hi}"/>
  <inertial pos="{l / 2} 0 0" mass="{MASSES[i]}" diaginertia="{ixx} {iyy} {izz}"/>
  <geom type="capsule" fromto="{RADIUS} 0 0 {l - RADIUS} 0 0" size="{RADIUS}"/>
  {body}
</body>"""
    if control == "torque":
        actuators = "".join(
            f'<motor joint="joint{i}" gear="{TORQUE[i]}" ctrlrange="-1 1"/>' for i in range(3))
    else:
        # A velocity servo whose force is capped at the torque limit, as in armprior.
        actuators = "".join(
            f'<velocity joint="joint{i}" kv="1000" forcerange="{-TORQUE[i]} {TORQUE[i]}" '
            f'forcelimited="true"/>' for i in range(3))
    return f"""<mujoco model="arm">
<option timestep="{CONTROL_PERIOD / SUBSTEPS}" gravity="0 0 0" iterations="{ITERATIONS}"/>
<worldbody>{body}</worldbody>
<actuator>{actuators}</actuator>
</mujoco>"""


def bench_pybullet(control, actions):
    import pybullet as p
    client = p.connect(p.DIRECT)
    p.setGravity(0, 0, 0)
    p.setTimeStep(CONTROL_PERIOD / SUBSTEPS)
    p.setPhysicsEngineParameter(numSolverIterations=ITERATIONS)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(urdf())
    arm = p.loadURDF(f.name, useFixedBase=True, flags=p.URDF_USE_SELF_COLLISION)
    os.unlink(f.name)
    joints = list(range(3))

    def reset():
        for j in joints:
            p.resetJointState(arm, j, HOME[j], 0.0)
        if control == "torque":
            # PyBullet's default velocity motors hold the joints: switch them off.
            p.setJointMotorControlArray(arm, joints, p.VELOCITY_CONTROL, forces=[0.0] * 3)

    reset()
    start = time.perf_counter()
    for k, a in enumerate(actions):
        if k % EPISODE == 0:
            reset()
        if control == "torque":
            p.setJointMotorControlArray(arm, joints, p.TORQUE_CONTROL, forces=(a * TORQUE).tolist())
        else:
            p.setJointMotorControlArray(arm, joints, p.VELOCITY_CONTROL,
                                        targetVelocities=(a * VELOCITY).tolist(),
                                        forces=TORQUE.tolist())
        for _ in range(SUBSTEPS):
            p.stepSimulation()
        # Read the state, as any controller must.
        p.getJointStates(arm, joints)
    seconds = time.perf_counter() - start
    p.disconnect(client)
    return seconds


def bench_mujoco(control, actions):
    import mujoco
    model = mujoco.MjModel.from_xml_string(mjcf(control))
    data = mujoco.MjData(model)

    def reset():
        mujoco.mj_resetData(model, data)
        data.qpos[:] = HOME

    reset()
    start = time.perf_counter()
    for k, a in enumerate(actions):
        if k % EPISODE == 0:
            reset()
        data.ctrl[:] = a if control == "torque" else a * VELOCITY
        for _ in range(SUBSTEPS):
            mujoco.mj_step(model, data)
        data.qpos.copy(), data.qvel.copy()
    return time.perf_counter() - start


def main():
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 20000
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, 3))
    for control in ("torque", "velocity"):
        for name, fn in (("pybullet", bench_pybullet), ("mujoco", bench_mujoco)):
            seconds = fn(control, actions)
            print(json.dumps({"simulator": name, "control": control, "steps": steps,
                              "seconds": round(seconds, 4),
                              "steps_per_second": round(steps / seconds, 1)}), flush=True)


if __name__ == "__main__":
    main()
