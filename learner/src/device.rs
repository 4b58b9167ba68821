//! Which device libtorch computes on, from `train.device`.
//!
//! libtorch splits into `libtorch_cpu` and `libtorch_cuda`, and the CUDA half registers itself
//! only when it is loaded. Nothing in a tch binary calls into `libtorch_cuda` directly, so the
//! linker's `--as-needed` drops it and `tch::Cuda::is_available()` is false even on a GPU
//! machine (tch-rs issues 329, 904, 980). Linking it with `--no-as-needed` instead would make
//! every binary fail to start where its CUDA libraries (cuBLAS, cuDNN, ... ~3 GB) are not
//! installed, which is every CPU machine. So it is loaded here at run time, once, and only
//! when `train.device` is `cuda` or `auto`: if it or a library it needs is missing, `auto`
//! falls back to the CPU and says why, and `cuda` is an error that says what to install.

use std::sync::OnceLock;

use armprior_common::DeviceChoice;
use tch::Device;

use crate::{Error, Result};

/// The library whose loading registers libtorch's CUDA backend, found through the binary's
/// rpath (build/rpath.rs), where the set-up script unpacked it.
const CUDA_LIBRARY: &str = "libtorch_cuda.so";

/// The libtorch device `choice` names on this machine.
pub fn resolve(choice: DeviceChoice) -> Result<Device> {
    match choice {
        DeviceChoice::Cpu => Ok(Device::Cpu),
        DeviceChoice::Cuda => match cuda() {
            Ok(device) => Ok(device),
            Err(why) => Err(Error::Core(armprior_common::Error::Config(format!(
                "train.device = \"cuda\", but {why}. On a machine with an NVIDIA GPU, \
                 ./scripts/setup.sh --cuda installs the CUDA libraries libtorch loads; \
                 train.device = \"cpu\" or \"auto\" runs on the CPU"
            )))),
        },
        DeviceChoice::Auto => Ok(cuda().unwrap_or_else(|why| {
            tracing::info!("train.device = \"auto\": computing on the CPU ({why})");
            Device::Cpu
        })),
    }
}

/// The first GPU, or why libtorch cannot use one.
fn cuda() -> std::result::Result<Device, String> {
    static LOADED: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    LOADED.get_or_init(load_cuda_backend).clone()?;
    if tch::Cuda::is_available() {
        Ok(Device::Cuda(0))
    } else {
        Err(format!(
            "{CUDA_LIBRARY} loaded and libtorch sees no CUDA device (no GPU, or its driver is \
             missing or too old)"
        ))
    }
}

fn load_cuda_backend() -> std::result::Result<(), String> {
    let name = std::ffi::CString::new(CUDA_LIBRARY).expect("no NUL in the library name");
    // SAFETY: dlopen with a valid C string; the handle is never closed, so the backend stays
    // registered for the life of the process, as linking it would keep it.
    let handle = unsafe { libc::dlopen(name.as_ptr(), libc::RTLD_NOW | libc::RTLD_GLOBAL) };
    if !handle.is_null() {
        return Ok(());
    }
    // SAFETY: dlerror returns null or a valid C string owned by the loader.
    let why = unsafe {
        let e = libc::dlerror();
        if e.is_null() {
            "an unknown dlopen error".to_owned()
        } else {
            std::ffi::CStr::from_ptr(e).to_string_lossy().into_owned()
        }
    };
    Err(format!("libtorch's CUDA backend did not load: {why}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_is_always_the_cpu_and_auto_is_a_usable_device() {
        assert_eq!(resolve(DeviceChoice::Cpu).unwrap(), Device::Cpu);
        // Whatever this machine has, auto gives a device a tensor can be made on.
        let device = resolve(DeviceChoice::Auto).unwrap();
        let x = tch::Tensor::ones([2], (tch::Kind::Float, device));
        assert_eq!(x.sum(tch::Kind::Float).double_value(&[]), 2.0);
        // And cuda is a device exactly when auto found one; otherwise an error naming the fix.
        match resolve(DeviceChoice::Cuda) {
            Ok(cuda) => assert_eq!(cuda, device),
            Err(e) => {
                assert_eq!(device, Device::Cpu);
                let e = e.to_string();
                assert!(
                    e.contains("train.device") && e.contains("setup.sh --cuda"),
                    "{e}"
                );
            }
        }
    }
}
