//! When Linux refuses this process the AMX tile state, the int8 path falls back to the
//! next kernel (AVX-512 VNNI here) and its results stay exact.
//!
//! The refusal is real, not simulated. Linux grants the tile data permission
//! (`arch_prctl(ARCH_REQ_XCOMP_PERM)`) only when every thread's alternate signal stack
//! can hold the larger signal frame, and refuses it (`ENOSPC`) otherwise. So the test
//! runs itself again as a child process, which installs a 4 KiB alternate signal stack
//! before anything asks for AMX; in that process [`Kernel::Amx`] must be unavailable,
//! [`Kernel::detect`] must pick the next kernel, and the int8 engine built with the
//! detected kernel must give bit for bit what the portable kernel gives.
//!
//! On a machine without AMX there is nothing to refuse, and the test says so.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use lsw_nn::engine::{Engine, EngineConfig, Int8Calibration, Int8Engine, Int8Workspace, Kernel};
use lsw_nn::{CnnConfig, CnnWeights};

const CHILD: &str = "LSW_NN_AMX_REFUSAL_CHILD";
const NAME: &str = "a_refused_amx_permission_falls_back_to_the_next_kernel";

#[test]
fn a_refused_amx_permission_falls_back_to_the_next_kernel() {
    if std::env::var_os(CHILD).is_some() {
        child();
        return;
    }
    if !cfg!(target_os = "linux") || !Kernel::Amx.is_available() {
        eprintln!("no AMX granted on this machine: nothing to refuse");
        return;
    }
    let out = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", NAME, "--nocapture", "--test-threads=1"])
        .env(CHILD, "1")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "child failed\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    // the child really ran the check (not an empty filter)
    assert!(
        stderr.contains("AMX refused; detected kernel:"),
        "child did not run the check\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
}

/// Installs a 4 KiB alternate signal stack on this thread: too small for a signal frame
/// with the AMX tile data, so Linux refuses the permission from now on.
#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
fn small_sigaltstack() {
    let stack: &'static mut [u8] = Box::leak(vec![0u8; 4096].into_boxed_slice());
    let ss = libc::stack_t {
        ss_sp: stack.as_mut_ptr().cast(),
        ss_flags: 0,
        ss_size: stack.len(),
    };
    // SAFETY: `ss` points at a leaked buffer that lives for the rest of the process,
    // and its size is given exactly; no old stack is asked for (null).
    let r = unsafe { libc::sigaltstack(&ss, std::ptr::null_mut()) };
    assert_eq!(r, 0, "sigaltstack: {}", std::io::Error::last_os_error());
}

#[cfg(not(target_os = "linux"))]
fn small_sigaltstack() {}

fn child() {
    small_sigaltstack();
    assert!(!Kernel::Amx.is_available(), "Linux granted AMX anyway");
    assert!(Kernel::Amx.require().is_err());
    let detected = Kernel::detect();
    assert_ne!(detected, Kernel::Amx);
    assert!(!Kernel::available().contains(&Kernel::Amx));
    eprintln!("AMX refused; detected kernel: {detected}");

    // The engine built without naming a kernel takes the detected one, and agrees with
    // the portable kernel exactly.
    let cfg = CnnConfig {
        window: 64,
        context: 128,
        layers: 3,
        channels: 8,
        ..CnnConfig::paper()
    };
    let engine = Engine::new(&CnnWeights::init(&cfg, 7).unwrap(), EngineConfig::default()).unwrap();
    let wl = engine.window_len();
    let n = 16;
    let x: Vec<f32> = (0..n * wl).map(|i| ((i as f32) * 0.37).sin()).collect();
    let calib = Int8Calibration::from_windows(&engine, &x, n).unwrap();
    let mut probs = Vec::new();
    for q in [
        Int8Engine::new(&engine, &calib, EngineConfig::default()).unwrap(),
        Int8Engine::with_kernel(&engine, &calib, EngineConfig::default(), Kernel::Portable)
            .unwrap(),
    ] {
        let mut ws = Int8Workspace::new(&q, n);
        let mut p = vec![0.0f32; n];
        q.forward(&x, n, &mut ws, &mut p).unwrap();
        probs.push((q.kernel(), p));
    }
    assert_eq!(probs[0].0, detected);
    assert_eq!(probs[0].1, probs[1].1, "{detected} differs from portable");
}
