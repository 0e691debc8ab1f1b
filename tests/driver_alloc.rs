//! The driver's 1 kHz hot path allocates nothing. After a warm-up that sizes the buffers,
//! many ticks of `Backend::read_into` on the simulated arm2 and every `DriverCore` step
//! (a command answering each state, the supervisor's decision, the state and encoder
//! messages filled in place) and the write that steps the plant make 0 heap allocations,
//! in the active mode and in the watchdog's hold. Counted on this thread by
//! `allocation-counter`'s global allocator.

use allocation_counter::measure;
use spine::msg::motor_command_t;
use spine::node::driver_core::{DriverCore, DriverCoreConfig};
use spine_drivers::{Backend, Dims, Mode, SafetyConfig, SimBackend, Supervisor};
use spine_sim::JointSample;

const P_US: i64 = 1000;
const SESSION: i64 = 99;
const TICKS: usize = 5000;

/// A driver loop without the bus: the sim backend, the core and a controller whose one
/// command message is rewritten in place every tick.
struct Rig {
    backend: SimBackend,
    core: DriverCore,
    sample: JointSample,
    cmd: motor_command_t,
}

impl Rig {
    fn new() -> Rig {
        let plant = spine_sim::config::plant_from_toml_str(include_str!(
            "../config/robots/arm2/plant.toml"
        ))
        .expect("arm2 plant.toml");
        let mut backend = SimBackend::new(plant).with_initial_state(vec![0.3, -0.2], vec![0.0; 2]);
        backend.open().expect("open");
        backend.enable().expect("enable");
        let safety = SafetyConfig::from_toml_str(include_str!("../config/robots/arm2/safety.toml"))
            .expect("arm2 safety.toml");
        let dims = Dims {
            actuators: 2,
            joints: 2,
        };
        let sup = Supervisor::new(safety, dims, SESSION).expect("supervisor");
        let core = DriverCore::new(
            sup,
            DriverCoreConfig {
                period_us: P_US,
                freeze_before_command: false,
                source_id: 1,
                start_utime: 0,
            },
        );
        let cmd = motor_command_t {
            source_id: 7,
            session_id: SESSION,
            mode: motor_command_t::MODE_TORQUE,
            num_joints: 2,
            value: vec![0.0; 2],
            ..Default::default()
        };
        Rig {
            backend,
            core,
            sample: JointSample::default(),
            cmd,
        }
    }

    /// One period; `answer`: the controller answers the state inside its window with a
    /// PD torque towards zero.
    fn tick(&mut self, answer: bool) {
        let t_us = self.core.begin_tick();
        self.backend.read_into(&mut self.sample).expect("read");
        self.core.read_ok();
        let seq = self.core.state(&self.sample).seq;
        self.core.state_sent(true, t_us);
        if answer {
            self.cmd.seq += 1;
            self.cmd.state_seq = seq;
            let s = &self.sample;
            for (i, v) in self.cmd.value.iter_mut().enumerate() {
                *v = -40.0 * s.position[i] - 8.0 * s.velocity[i];
            }
            assert!(self.core.on_command(&self.cmd, t_us + 300).is_accepted());
        }
        if let Some(c) = self.core.decide(t_us + 600, &self.sample) {
            self.backend.write(c, P_US as f64 * 1e-6).expect("write");
        }
        let _ = self.core.encoder(None, &self.sample);
        self.core.encoder_sent(true);
    }
}

#[test]
fn a_tick_of_read_into_the_core_and_write_allocates_nothing() {
    let mut r = Rig::new();
    // warm-up: the first ticks size every buffer (states, command, hold, encoder)
    for _ in 0..10 {
        r.tick(true);
    }
    assert_eq!(r.core.applied().mode, Mode::Active);
    let active = measure(|| {
        for _ in 0..TICKS {
            r.tick(true);
        }
    });
    assert_eq!(r.core.applied().mode, Mode::Active);
    // the controller stops: the watchdog trips and the supervisor holds (safe_mode = hold)
    for _ in 0..10 {
        r.tick(false);
    }
    assert_eq!(r.core.applied().mode, Mode::SafeWatchdog);
    let hold = measure(|| {
        for _ in 0..TICKS {
            r.tick(false);
        }
    });
    assert_eq!(r.core.applied().mode, Mode::SafeWatchdog);
    eprintln!(
        "allocations over {TICKS} ticks: active {} ({} bytes), hold {} ({} bytes)",
        active.count_total, active.bytes_total, hold.count_total, hold.bytes_total
    );
    assert_eq!(active.count_total, 0, "active ticks allocated");
    assert_eq!(hold.count_total, 0, "hold ticks allocated");
}

#[test]
fn the_counter_counts() {
    // the allocator is really installed: a tick of the allocating `read` is seen
    let mut r = Rig::new();
    r.tick(true);
    let info = measure(|| {
        let s = r.backend.read().expect("read");
        assert_eq!(s.position.len(), 2);
    });
    assert!(
        info.count_total >= 5,
        "read() allocates its sample: {info:?}"
    );
}

/// The rigid-body algorithms and the URDF plant allocate nothing per call once sized: the
/// UR5e of config/robots/ur5e, RNEA, CRBA, ABA and forward kinematics through
/// `rbd::Dynamics`, and 1 000 periods of `RigidBodyPlant::step` (4 RK4 substeps each).
#[test]
fn rigid_body_dynamics_and_the_urdf_plant_allocate_nothing() {
    use spine_sim::rigid_plant::RigidBodyPlant;
    use spine_sim::{ActuatorCommand, SimPlant};
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/robots/ur5e/ur5e.urdf");
    let robot = spine_urdf::Robot::load(&path, &spine_urdf::Selection::default()).expect("ur5e");
    let mut dynamics = robot.dynamics();
    let mut plant = RigidBodyPlant::new(robot.name(), robot.dynamics());
    plant.reset(&[0.1; 6], &[0.0; 6]).expect("reset");
    let cmd = ActuatorCommand::Torque(vec![1.0; 6]);
    let (q, v) = ([0.3, -1.2, 1.0, -0.5, 0.8, 0.2], [0.5; 6]);
    let mut out = [0.0; 6];
    let mut mass = nalgebra::DMatrix::zeros(6, 6);
    // warm-up: sizes everything
    plant.step(&cmd, 1e-3).expect("step");
    let n = measure(|| {
        for _ in 0..100 {
            dynamics.inverse(&q, &v, &v, &mut out).expect("sizes");
            dynamics.bias(&q, &v, &mut out).expect("sizes");
            dynamics.forward(&q, &v, &v, &mut out).expect("sizes");
            dynamics.mass(&q, &mut mass).expect("sizes");
            dynamics.energy(&q, &v).expect("sizes");
        }
        for _ in 0..1000 {
            plant.step(&cmd, 1e-3).expect("step");
        }
    });
    assert_eq!(n.count_total, 0, "{} allocations", n.count_total);
}

/// The bus side of a signed driver: each period the controller's command is signed into a
/// reused buffer and published (`secure::publish_buffered`), dispatched by
/// `Lcm::handle_timeout` on this thread, and verified and decoded in place in the handler
/// (`Verifier::open_into`), as the driver's handler does; the driver's state is signed and
/// published the same way. After a warm-up, none of it allocates on the Rust side (the
/// bus is `memq://`; liblcm's own C allocations are not counted).
#[test]
fn signed_commands_and_states_cross_the_bus_without_allocating() {
    use spine::auth::{Key, KeyRing, Policy, Signer, Verifier};
    use spine::lcm::Lcm;
    use spine::msg::joint_state_t;
    use spine::node::secure::publish_buffered;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::{Arc, Mutex};
    use std::time::Duration;

    const CH: &str = "ARM2/MOTOR_COMMAND";
    let mut ring = KeyRing::new();
    ring.add(Key::generate("controller", None).expect("key"))
        .expect("ring");
    ring.add(Key::generate("driver", None).expect("key"))
        .expect("ring");
    let policy = Policy::from_toml_str(
        "tolerance_ms = 60000\n[[allow]]\nroles = [\"controller\"]\nrobots = [\"ARM2\"]\nchannels = [\"MOTOR_COMMAND\"]\n",
        "test policy",
    )
    .expect("policy");
    let mut ctrl = Signer::new(ring.clone(), "controller", 7).expect("signer");
    let mut driver = Signer::new(ring.clone(), "driver", 1).expect("signer");
    let verifier = Arc::new(Mutex::new(Verifier::new(ring, policy)));
    let mut lcm = Lcm::new(Some("memq://")).expect("memq");
    let publisher = lcm.publisher();
    let accepted = Arc::new(AtomicU64::new(0));
    let (v, acc) = (Arc::clone(&verifier), Arc::clone(&accepted));
    let mut slot = motor_command_t::default();
    let _sub = lcm
        .subscribe_raw(CH, move |m| {
            let Ok(mut v) = v.lock() else { return };
            if v.open_into(m.channel, m.data, m.recv_utime, &mut slot, |c| c.source_id)
                .is_ok()
            {
                acc.fetch_add(1, Ordering::Relaxed);
            }
        })
        .expect("subscribe");
    let mut r = Rig::new();
    r.cmd.source_id = 7;
    // the driver's state message, as its core fills it (a clone: derived clone_from
    // reallocates, which the driver never does); re-stamped each period
    r.tick(true);
    let mut state: joint_state_t = r.core.state(&r.sample).clone();
    let (mut cmd_buf, mut state_buf) = (Vec::new(), Vec::new());
    let mut period = |r: &mut Rig| {
        r.tick(true);
        state.seq += 1;
        publish_buffered(
            &publisher,
            Some(&mut driver),
            "ARM2/JOINT_STATE",
            &state,
            &mut state_buf,
        )
        .expect("state");
        publish_buffered(&publisher, Some(&mut ctrl), CH, &r.cmd, &mut cmd_buf).expect("command");
        while lcm.handle_timeout(Duration::ZERO).expect("handle") {}
    };
    for _ in 0..10 {
        period(&mut r);
    }
    let before = accepted.load(Ordering::Relaxed);
    let info = measure(|| {
        for _ in 0..1000 {
            period(&mut r);
        }
    });
    assert_eq!(
        accepted.load(Ordering::Relaxed) - before,
        1000,
        "every command verified"
    );
    eprintln!(
        "signed bus path, 1000 periods: {} allocations ({} bytes)",
        info.count_total, info.bytes_total
    );
    assert_eq!(info.count_total, 0, "the signed bus path allocated");
}
