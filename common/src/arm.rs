//! The 3-DoF arm as a rapier3d multibody: three links on revolute joints about +z from a fixed
//! base, driven by joint torques or joint velocity motors, in a horizontal plane or (with
//! gravity toward -y) a vertical one. It holds physics state only; the
//! task (targets, reward, observation) lives in [`crate::env`].
//!
//! Things rapier 0.36 does that the code below relies on (probed here, see the README's
//! design notes):
//! - Multibody (reduced-coordinate) joints match the hand-written planar dynamics; impulse
//!   joints drift. `forward_kinematics` must run once before the first step, or the fixed root
//!   counts as free and the multibody has 9 dofs instead of 3.
//! - Multibody joints start with a damping of 0.1 per dof: it is overwritten with the config's.
//! - There is no joint-torque call: a joint torque is an equal and opposite pair of body
//!   torques on the two links it joins, and `add_torque` accumulates until `reset_torques`.
//! - A velocity motor's factor is a damping gain that must be far above 1/dt; its max force is
//!   the joint's torque limit.
//! - Self-contacts are on for multibodies; `contacts_enabled(false)` on each joint removes only
//!   the pair that joint connects, so link 1 and link 3 still collide.

use rapier3d::prelude::*;

use crate::config::{ControlMode, EnvConfig, Plane};
use crate::kinematics::Joints;
use crate::N_JOINTS;

/// A freshly built rapier world holding the arm at a given pose, at rest.
///
/// Built anew on every reset: rebuilding costs tens of microseconds and, unlike resetting in
/// place, leaves no contact or warm-start state behind, so an episode depends only on its
/// seed and actions.
pub struct ArmSim {
    world: PhysicsWorld,
    joints: [MultibodyJointHandle; N_JOINTS],
    links: [RigidBodyHandle; N_JOINTS],
    control: ControlMode,
    torque_limits: Joints,
    velocity_limits: Joints,
    velocity_motor_gain: f64,
    substeps: u32,
}

impl ArmSim {
    /// Build the arm at joint angles `q0` (rad) with zero velocity.
    pub fn new(cfg: &EnvConfig, q0: &Joints) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = match cfg.plane {
            // In a horizontal plane gravity acts along the joint axes and does no work, so it
            // is left out.
            Plane::Horizontal => Vector::ZERO,
            // In a vertical one +y is up.
            Plane::Vertical => Vector::new(0.0, -cfg.gravity as Real, 0.0),
        };
        world.integration_parameters.dt = (cfg.control_period / f64::from(cfg.substeps)) as Real;
        world.integration_parameters.num_solver_iterations = cfg.solver_iterations as usize;

        let base = world.insert_body(RigidBodyBuilder::fixed());
        let mut parent = base;
        let mut parent_length = 0.0;
        let mut joints = Vec::with_capacity(N_JOINTS);
        let mut links = Vec::with_capacity(N_JOINTS);
        for i in 0..N_JOINTS {
            let (length, mass) = (cfg.link_lengths[i], cfg.link_masses[i]);
            // The body frame sits at the proximal joint with +x along the link. Mass properties
            // are given in that body frame (a collider's would be in the collider's frame).
            let rod_inertia = mass * length * length / 12.0;
            let axial_inertia = mass * cfg.link_radius * cfg.link_radius / 2.0;
            let mprops = MassProperties::new(
                Vector::new((length / 2.0) as Real, 0.0, 0.0),
                mass as Real,
                Vector::new(
                    axial_inertia as Real,
                    rod_inertia as Real,
                    rod_inertia as Real,
                ),
            );
            let body = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .additional_mass_properties(mprops)
                    .can_sleep(false),
            );
            let half_height = (length / 2.0 - cfg.link_radius).max(0.0);
            let collider = ColliderBuilder::capsule_x(half_height as Real, cfg.link_radius as Real)
                .translation(Vector::new((length / 2.0) as Real, 0.0, 0.0))
                .density(0.0)
                .friction(0.0);
            world.insert_collider(collider, Some(body));

            let mut joint = RevoluteJointBuilder::new(Vector::Z)
                .local_anchor1(Vector::new(parent_length as Real, 0.0, 0.0))
                .local_anchor2(Vector::ZERO)
                .limits([
                    cfg.joint_limits[i][0] as Real,
                    cfg.joint_limits[i][1] as Real,
                ])
                .contacts_enabled(false);
            if cfg.control == ControlMode::Velocity {
                joint = joint
                    .motor_velocity(0.0, cfg.velocity_motor_gain as Real)
                    .motor_max_force(cfg.torque_limits[i] as Real);
            }
            let handle = world
                .insert_multibody_joint(parent, body, joint)
                .expect("a chain of new bodies is always a valid multibody");
            joints.push(handle);
            links.push(body);
            parent = body;
            parent_length = length;
        }

        let (multibody, _) = world
            .multibody_joints
            .get_mut(joints[0])
            .expect("the joint was just inserted");
        // The first forward kinematics turns the fixed root's free joint into a fixed one
        // (9 dofs -> 3); only then do the displacements index the three revolute joints.
        multibody.forward_kinematics(&world.bodies, true);
        let displacement: Vec<Real> = q0.iter().map(|&q| q as Real).collect();
        multibody.apply_displacements(&displacement);
        multibody.forward_kinematics(&world.bodies, true);
        multibody.update_rigid_bodies(&mut world.bodies, true);
        for (d, &damping) in multibody.damping_mut().iter_mut().zip(&cfg.joint_damping) {
            *d = damping as Real;
        }

        Self {
            world,
            joints: joints.try_into().expect("N_JOINTS joints"),
            links: links.try_into().expect("N_JOINTS links"),
            control: cfg.control,
            torque_limits: cfg.torque_limits,
            velocity_limits: cfg.velocity_limits,
            velocity_motor_gain: cfg.velocity_motor_gain,
            substeps: cfg.substeps,
        }
    }

    /// Hold `action` (each component in [-1, 1], already clipped) for one control period.
    pub fn step(&mut self, action: &Joints) {
        match self.control {
            ControlMode::Torque => self.apply_torques(action),
            ControlMode::Velocity => self.set_motor_velocities(action),
        }
        for _ in 0..self.substeps {
            self.world.step();
        }
    }

    fn apply_torques(&mut self, action: &Joints) {
        for &link in &self.links {
            self.world.bodies[link].reset_torques(false);
        }
        for i in 0..N_JOINTS {
            let torque = Vector::Z * (action[i] * self.torque_limits[i]) as Real;
            self.world.bodies[self.links[i]].add_torque(torque, false);
            if i > 0 {
                self.world.bodies[self.links[i - 1]].add_torque(-torque, false);
            }
        }
    }

    fn set_motor_velocities(&mut self, action: &Joints) {
        let (multibody, _) = self
            .world
            .multibody_joints
            .get_mut(self.joints[0])
            .expect("the arm's joints live as long as the world");
        for i in 0..N_JOINTS {
            let link = multibody.link_mut(i + 1).expect("links 1..=3 exist");
            link.joint.data.set_motor_velocity(
                JointAxis::AngX,
                (action[i] * self.velocity_limits[i]) as Real,
                self.velocity_motor_gain as Real,
            );
        }
    }

    /// Joint angles (rad) and joint velocities (rad/s).
    pub fn joint_state(&self) -> (Joints, Joints) {
        let (multibody, _) = self
            .world
            .multibody_joints
            .get(self.joints[0])
            .expect("the arm's joints live as long as the world");
        let velocities = multibody.generalized_velocity();
        let mut q = [0.0; N_JOINTS];
        let mut qdot = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            let link = multibody.link(i + 1).expect("links 1..=3 exist");
            // A revolute joint's one free axis is its local AngX: coordinate 3 of 6.
            q[i] = f64::from(link.joint().coords()[3]);
            qdot[i] = f64::from(velocities[link.assembly_id()]);
        }
        (q, qdot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::joint_positions;

    /// World pose of link `i` (0-based) as (origin x, origin y, angle about z).
    fn link_pose(sim: &ArmSim, i: usize) -> [f64; 3] {
        let body = &sim.world.bodies[sim.links[i]];
        let p = body.translation();
        let x_axis = body.rotation() * Vector::X;
        [
            f64::from(p.x),
            f64::from(p.y),
            f64::from(x_axis.y).atan2(f64::from(x_axis.x)),
        ]
    }

    /// An angle wrapped to (-pi, pi].
    fn wrap_angle(a: f64) -> f64 {
        let two_pi = std::f64::consts::TAU;
        let mut w = a.rem_euclid(two_pi);
        if w > std::f64::consts::PI {
            w -= two_pi;
        }
        w
    }

    #[test]
    fn wrap_angle_maps_into_half_open_interval() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn multibody_has_three_dofs_and_starts_at_the_given_pose() {
        let cfg = EnvConfig::default();
        let q0 = [0.35, 1.7, 0.6];
        let sim = ArmSim::new(&cfg, &q0);
        let (q, qdot) = sim.joint_state();
        for i in 0..3 {
            assert!((q[i] - q0[i]).abs() < 1e-6, "q = {q:?}");
            assert_eq!(qdot[i], 0.0);
        }
        // Each link body sits at the joint that planar forward kinematics puts it at, and
        // points along phi_i = q_1 + .. + q_i.
        let points = joint_positions(&cfg.link_lengths, &q0);
        let mut phi = 0.0;
        for i in 0..3 {
            phi += q0[i];
            let [x, y, angle] = link_pose(&sim, i);
            assert!((x - points[i][0]).abs() < 1e-5 && (y - points[i][1]).abs() < 1e-5);
            assert!(wrap_angle(angle - phi).abs() < 1e-5);
        }
    }

    /// The joint angles after one second from rest at the home pose, holding `action`.
    fn after_a_second(cfg: &EnvConfig, action: impl Fn(&Joints) -> Joints) -> (Joints, Joints) {
        let mut sim = ArmSim::new(cfg, &cfg.home_pose);
        for _ in 0..25 {
            let (q, _) = sim.joint_state();
            sim.step(&action(&q));
        }
        (cfg.home_pose, sim.joint_state().0)
    }

    #[test]
    fn a_vertical_arm_falls_unless_held_by_its_holding_torques() {
        let cfg = EnvConfig {
            plane: crate::config::Plane::Vertical,
            torque_limits: [12.0, 5.0, 1.5],
            ..EnvConfig::default()
        };
        // Unheld, gravity turns the shoulder clockwise: at the home pose it needs 4.2 N m.
        let (home, q) = after_a_second(&cfg, |_| [0.0; 3]);
        assert!(q[0] < home[0] - 0.1, "{q:?} from {home:?}");
        // Held by holding_torques (the same masses and levers rapier integrates), it stays.
        let hold = |q: &Joints| {
            let tau = cfg.holding_torques(q);
            std::array::from_fn(|j| tau[j] / cfg.torque_limits[j])
        };
        let (home, q) = after_a_second(&cfg, hold);
        for j in 0..3 {
            assert!((q[j] - home[j]).abs() < 1e-3, "{q:?} from {home:?}");
        }
        // In a horizontal plane gravity does no work: unheld, it stays.
        let flat = EnvConfig::default();
        let (home, q) = after_a_second(&flat, |_| [0.0; 3]);
        for j in 0..3 {
            assert!((q[j] - home[j]).abs() < 1e-6, "{q:?} from {home:?}");
        }
    }

    #[test]
    fn positive_torque_turns_the_shoulder_counter_clockwise() {
        let cfg = EnvConfig::default();
        let mut sim = ArmSim::new(&cfg, &[0.0, 0.5, 0.5]);
        for _ in 0..5 {
            sim.step(&[1.0, 0.0, 0.0]);
        }
        let (q, qdot) = sim.joint_state();
        assert!(q[0] > 0.0 && qdot[0] > 0.0, "q = {q:?}, qdot = {qdot:?}");
    }

    #[test]
    fn velocity_motor_tracks_its_target() {
        let cfg = EnvConfig {
            control: ControlMode::Velocity,
            ..EnvConfig::default()
        };
        let mut sim = ArmSim::new(&cfg, &[0.0, 0.5, 0.5]);
        for _ in 0..5 {
            sim.step(&[0.4, -0.2, 0.1]);
        }
        let (_, qdot) = sim.joint_state();
        // 0.4 * 2.5 = 1.0, -0.2 * 3.0 = -0.6, 0.1 * 4.0 = 0.4 rad/s.
        for (got, want) in qdot.iter().zip([1.0, -0.6, 0.4]) {
            assert!((got - want).abs() < 0.02, "qdot = {qdot:?}");
        }
    }

    #[test]
    fn full_shoulder_torque_settles_at_torque_over_damping() {
        // Terminal velocity under full torque is torque / damping: 6 / 1.5 = 4 rad/s at the
        // shoulder (the arm's inertia only sets how fast it gets there).
        let cfg = EnvConfig::default();
        // Straight arm: I = 1.0 0.4^2 / 3 + 0.7 (0.575^2 + 0.35^2/12) + 0.3 (0.875^2 + 0.25^2/12) = 0.52
        // kg m^2, a time constant I / b = 0.35 s; 1.6 s is 4.6 time constants, and from
        // q_1 = -3 the shoulder turns about 5 rad, short of its limit at pi.
        let mut sim = ArmSim::new(&cfg, &[-3.0, 0.0, 0.0]);
        for _ in 0..40 {
            sim.step(&[1.0, 0.0, 0.0]);
        }
        let (_, qdot) = sim.joint_state();
        assert!((qdot[0] - 4.0).abs() < 0.1, "qdot = {qdot:?}");
    }
}
