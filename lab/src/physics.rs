//! Rigid-body physics with rapier: settling a threaded mug on a hook (the
//! dataset's ground truth, DESIGN §8) and the drop test used by evaluation.
//!
//! The rack is a fixed body, the mug a dynamic one; both collide through the
//! same exact convex parts the success test uses. Everything is deterministic
//! for a given start pose (rapier is deterministic on one machine).

use lhgd_engine::geometry::{Pose, Real, Vec3, pose, poses_close, rot_from_axes};
use lhgd_engine::scene::success::verdict;
use lhgd_engine::scene::{Mug, Rack};
use parry3d::shape::SharedShape;
use rapier3d::prelude::{ColliderBuilder, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle};

/// Simulation settings (SI units).
#[derive(Debug, Clone)]
pub struct SimParams {
    /// Integration step (s).
    pub dt: Real,
    /// Longest settling time before giving up (s).
    pub max_time: Real,
    /// At rest when the pose stays within this distance (m) …
    pub rest_linear: Real,
    /// … and this angle (degrees) of where it was …
    pub rest_angular_deg: Real,
    /// … for this long (s). A pose window, not a speed threshold: a hung mug
    /// keeps a sub-degree pendulum tremor (ω₀ ≈ 14 rad/s) whose *speed* stays
    /// above any useful threshold while its pose no longer changes.
    pub rest_hold: Real,
    /// Coulomb friction of both bodies (glazed ceramic on coated steel ≈ 0.4).
    pub friction: Real,
    /// A mug whose origin falls this far below its start has fallen (m).
    pub fall_drop: Real,
    /// rapier's length unit (m): scales its contact tolerances.
    pub length_unit: Real,
    pub solver_iterations: usize,
    /// Velocity damping (1/s): air drag and, for the angular part, the rolling
    /// resistance of a handle on a rod, which rapier's point contacts lack (a
    /// round handle on a round rod would otherwise swing for tens of seconds).
    /// With these a mug comes to rest in a second or two, as a real one does.
    pub linear_damping: Real,
    pub angular_damping: Real,
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            dt: 1.0 / 240.0,
            max_time: 8.0,
            rest_linear: 0.001,
            rest_angular_deg: 1.0,
            rest_hold: 0.5,
            friction: 0.4,
            fall_drop: 0.08,
            length_unit: 0.01,
            solver_iterations: 8,
            linear_damping: 1.0,
            angular_damping: 3.0,
        }
    }
}

/// Where a simulated mug ended up.
#[derive(Debug, Clone, Copy)]
pub struct Settled {
    /// Final mug pose, world frame.
    pub pose: Pose,
    /// Simulated seconds until rest (or `max_time`).
    pub time: Real,
    /// Whether it came to rest within `max_time`.
    pub at_rest: bool,
    /// Whether it dropped more than `fall_drop` below its start.
    pub fell: bool,
    /// Linear (m/s) and angular (rad/s) speed at the end.
    pub speed: (Real, Real),
}

fn hulls(parts: &[lhgd_engine::scene::solid::ConvexPart]) -> Vec<(Pose, SharedShape)> {
    parts
        .iter()
        .map(|p| (Pose::IDENTITY, SharedShape::new(p.hull.clone())))
        .collect()
}

/// Overlapping balls along a polyline, spaced at half the radius (surface
/// ripple 3 % of the radius, 0.15 mm on a 5 mm rod).
fn ball_chain(centreline: &[Vec3], radius: Real) -> Vec<(Pose, SharedShape)> {
    let spacing = 0.5 * radius;
    let mut out = Vec::new();
    for w in centreline.windows(2) {
        let n = ((w[1] - w[0]).length() / spacing).ceil().max(1.0) as usize;
        for k in 0..n {
            let c = w[0] + (w[1] - w[0]) * (k as Real / n as Real);
            out.push((Pose::from_translation(c), SharedShape::ball(radius)));
        }
    }
    if let Some(&last) = centreline.last() {
        out.push((Pose::from_translation(last), SharedShape::ball(radius)));
    }
    out
}

/// Boxes along a straight-segment polyline with a rectangular section
/// (`thickness` along the up-projected normal, `width` across), as the sweep builds it.
fn box_chain(centreline: &[Vec3], width: Real, thickness: Real) -> Vec<(Pose, SharedShape)> {
    centreline
        .windows(2)
        .map(|w| {
            let d = (w[1] - w[0]).normalize();
            let n = Vec3::Z.reject_from_normalized(d).normalize();
            let rot = rot_from_axes(d, n, d.cross(n));
            let half = Vec3::new(0.5 * (w[1] - w[0]).length(), 0.5 * thickness, 0.5 * width);
            (
                pose(rot, (w[0] + w[1]) * 0.5),
                SharedShape::cuboid(half.x, half.y, half.z),
            )
        })
        .collect()
}

/// The mug's collision shapes for rapier. The handle tube becomes a chain of
/// balls and round rods chains of balls too: parry 0.31's segment–segment
/// closest points are wrong for some skew segments (11.97 mm reported where
/// brute force finds 3.81 mm; `dbg` case in ARCHITECTURE.md), which broke
/// capsule contacts and polyhedron tubes alike and let handles sink 5 mm into
/// rods. Ball–ball contact is analytic. The body keeps its exact hull parts.
/// A user mug without parameters keeps all hulls.
pub fn mug_shapes(mug: &Mug) -> Vec<(Pose, SharedShape)> {
    match &mug.meta.params {
        Some(p) => {
            let body = &mug.solid.parts[..lhgd_engine::scene::mug::BODY_SEGMENTS + 1];
            let mut shapes = hulls(body);
            shapes.extend(ball_chain(&p.handle_centreline(), p.handle_radius));
            shapes
        }
        None => hulls(&mug.solid.parts),
    }
}

/// The rack's collision shapes: base and post hulls, round rods as ball
/// chains, rectangular rods as oriented boxes.
pub fn rack_shapes(rack: &Rack) -> Vec<(Pose, SharedShape)> {
    let mut shapes = hulls(&rack.solid.parts[..2]);
    for hook in &rack.hooks {
        match hook.section {
            lhgd_engine::scene::rack::Section::Round { radius } => {
                shapes.extend(ball_chain(&hook.centreline, radius));
            }
            lhgd_engine::scene::rack::Section::Rect { width, thickness } => {
                shapes.extend(box_chain(&hook.centreline, width, thickness));
            }
        }
    }
    shapes
}

/// A world holding one fixed rack; mugs are added per simulation.
struct Scene {
    world: PhysicsWorld,
    mug: RigidBodyHandle,
}

impl Scene {
    fn new(mug: &Mug, mug_pose: &Pose, rack: &Rack, rack_pose: &Pose, params: &SimParams) -> Scene {
        let mut world = PhysicsWorld {
            gravity: Vec3::new(0.0, 0.0, -9.81),
            ..Default::default()
        };
        world.integration_parameters.dt = params.dt;
        // rapier's tolerances are relative to a length unit of 1 m by default:
        // 5 mm allowed penetration and 5 cm contact recycling — the size of a
        // whole mug handle. Our features are millimetres, so work in centimetres.
        world.integration_parameters.length_unit = params.length_unit;
        world.integration_parameters.num_solver_iterations = params.solver_iterations;
        world.insert(
            RigidBodyBuilder::fixed().pose(*rack_pose),
            ColliderBuilder::compound(rack_shapes(rack)).friction(params.friction),
        );
        let (handle, _) = world.insert(
            RigidBodyBuilder::dynamic()
                .pose(*mug_pose)
                .can_sleep(false)
                .linear_damping(params.linear_damping)
                .angular_damping(params.angular_damping),
            ColliderBuilder::compound(mug_shapes(mug))
                .mass(mug.meta.mass)
                .friction(params.friction),
        );
        Scene { world, mug: handle }
    }

    /// Step until the mug rests for `rest_hold`, falls, or `duration` passes.
    fn run(&mut self, duration: Real, params: &SimParams, stop_at_rest: bool) -> Settled {
        let start_z = self.world.bodies[self.mug].translation().z;
        let steps = (duration / params.dt).ceil() as usize;
        let hold_steps = (params.rest_hold / params.dt).ceil() as usize;
        let mut still = 0usize;
        let mut anchor = *self.world.bodies[self.mug].position();
        let mut t = 0.0;
        for _ in 0..steps {
            self.world.step();
            t += params.dt;
            let body = &self.world.bodies[self.mug];
            let now = *body.position();
            if poses_close(&now, &anchor, params.rest_linear, params.rest_angular_deg) {
                still += 1;
            } else {
                anchor = now;
                still = 0;
            }
            let fell = start_z - body.translation().z > params.fall_drop;
            if fell || (stop_at_rest && still >= hold_steps) {
                return Settled {
                    pose: *body.position(),
                    time: t,
                    at_rest: !fell,
                    fell,
                    speed: (body.linvel().length(), body.angvel().length()),
                };
            }
        }
        let body = &self.world.bodies[self.mug];
        Settled {
            pose: *body.position(),
            time: t,
            at_rest: still >= hold_steps,
            fell: start_z - body.translation().z > params.fall_drop,
            speed: (body.linvel().length(), body.angvel().length()),
        }
    }
}

/// Release the mug at `mug_pose` (world) and simulate until it rests.
pub fn settle(mug: &Mug, mug_pose: &Pose, rack: &Rack, rack_pose: &Pose, params: &SimParams) -> Settled {
    Scene::new(mug, mug_pose, rack, rack_pose, params).run(params.max_time, params, true)
}

/// Outcome of the physics success check.
#[derive(Debug, Clone, Copy)]
pub struct DropTest {
    /// Still hangs (threaded on a hook, not fallen) after the drop time.
    pub hangs: bool,
    /// The hook it hangs on.
    pub hook: Option<usize>,
    pub final_pose: Pose,
}

/// Seconds simulated by the drop test (DESIGN §8).
pub const DROP_TEST_TIME: Real = 2.0;

/// The physics success check of evaluation: release the mug at `mug_pose`,
/// simulate [`DROP_TEST_TIME`], report whether it still hangs and on which hook.
pub fn drop_test(mug: &Mug, mug_pose: &Pose, rack: &Rack, rack_pose: &Pose) -> DropTest {
    let params = SimParams::default();
    let end = Scene::new(mug, mug_pose, rack, rack_pose, &params).run(DROP_TEST_TIME, &params, false);
    let v = verdict(mug, &end.pose, rack, rack_pose);
    DropTest {
        hangs: !end.fell && v.hook.is_some(),
        hook: v.hook.filter(|_| !end.fell),
        final_pose: end.pose,
    }
}
