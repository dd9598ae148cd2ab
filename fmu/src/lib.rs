//! The shared library of an sph-cosim FMU: the FMI 3.0 C API (`fmi3Functions.h`, Co-Simulation)
//! over [`sph_cosim::fmi::FmuInstance`].
//!
//! Every entry point checks its pointers, runs inside `catch_unwind` (no panic crosses the C
//! boundary: one becomes `fmi3Error`, logged, the instance marked unusable until `fmi3Reset` or
//! `fmi3SetFMUState`), and logs each failure through the master's `logMessage` callback with the
//! category of its status. Model Exchange and Scheduled Execution, clocks, and variable types other
//! than Float64 are not offered; their functions exist (masters bind the whole API) and return
//! `fmi3Error`, or `fmi3OK` for an empty request.

#![allow(non_snake_case, clippy::missing_safety_doc)]

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use sph_cosim::fmi::{FmiError, FmiStatus, FmuInstance, FmuState};

/// `fmi3Status` as C sees it.
pub type Fmi3Status = c_int;
/// `fmi3ValueReference`.
pub type Fmi3ValueReference = u32;
/// `fmi3LogMessageCallback`.
pub type Fmi3LogMessage = Option<
    unsafe extern "C" fn(
        instance_environment: *mut c_void,
        status: Fmi3Status,
        category: *const c_char,
        message: *const c_char,
    ),
>;

const ERROR: Fmi3Status = FmiStatus::Error as Fmi3Status;

/// What an `fmi3Instance` points to.
struct Instance {
    fmu: FmuInstance,
    environment: *mut c_void,
    log_message: Fmi3LogMessage,
    /// `loggingOn` / `fmi3SetDebugLogging`: whether `logEvents` messages are sent (failures always are).
    debug: bool,
}

impl Instance {
    /// Sends a message to the master's logger (a NUL inside becomes a space).
    fn log(&self, status: FmiStatus, message: &str) {
        if status == FmiStatus::Ok && !self.debug {
            return;
        }
        log_to(
            self.log_message,
            self.environment,
            &format!("{}: {message}", self.fmu.name()),
            status,
        );
    }
}

fn log_to(log_message: Fmi3LogMessage, environment: *mut c_void, message: &str, status: FmiStatus) {
    let Some(log) = log_message else { return };
    let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
    let category = CString::new(status.category()).unwrap_or_default();
    // SAFETY: the callback and its environment are the master's, given at instantiation; the
    // strings live until it returns.
    unsafe {
        log(
            environment,
            status as Fmi3Status,
            category.as_ptr(),
            text.as_ptr(),
        )
    };
}

/// The text of a caught panic.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".to_string())
}

/// Runs `f` on the instance behind `instance`: `fmi3Error` for a null instance, the error's status
/// (logged) for a refusal, `fmi3Error` (logged, instance marked unusable) for a panic.
fn with_instance(
    instance: *mut c_void,
    call: &str,
    f: impl FnOnce(&mut Instance) -> Result<FmiStatus, FmiError>,
) -> Fmi3Status {
    if instance.is_null() {
        return ERROR;
    }
    // SAFETY: a non-null fmi3Instance is one this library made with `Box::into_raw` and the master
    // has not freed (FMI 3.0 §2.2.4); the master does not call one instance from two threads at once.
    let inst = unsafe { &mut *(instance as *mut Instance) };
    match catch_unwind(AssertUnwindSafe(|| f(inst))) {
        Ok(Ok(status)) => status as Fmi3Status,
        Ok(Err(e)) => {
            inst.log(e.status, &format!("{call}: {}", e.message));
            e.status as Fmi3Status
        }
        Err(payload) => {
            let why = format!("{call}: internal fault ({})", panic_text(payload.as_ref()));
            let _ = catch_unwind(AssertUnwindSafe(|| {
                inst.fmu.mark_broken(why.clone());
                inst.log(FmiStatus::Error, &why);
            }));
            ERROR
        }
    }
}

/// A C array as a slice (`n` = 0 allows a null pointer).
unsafe fn input<'a, T>(p: *const T, n: usize, what: &str) -> Result<&'a [T], FmiError> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(FmiError::error(format!("{what} is null")));
    }
    // SAFETY: the master passes an array of n elements (FMI 3.0 §2.2.6).
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// A writable C array as a slice.
unsafe fn output<'a, T>(p: *mut T, n: usize, what: &str) -> Result<&'a mut [T], FmiError> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(FmiError::error(format!("{what} is null")));
    }
    // SAFETY: the master passes room for n elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

unsafe fn text(p: *const c_char) -> Option<String> {
    if p.is_null() {
        return None;
    }
    // SAFETY: FMI strings are NUL-terminated.
    Some(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

// ---- Inquire version and set debug logging (FMI 3.0 §2.3.1) ----

/// `fmi3GetVersion`.
#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// `fmi3SetDebugLogging`: turns the `logEvents` messages on or off (failures are always logged).
#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    instance: *mut c_void,
    logging_on: bool,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Fmi3Status {
    with_instance(instance, "fmi3SetDebugLogging", |i| {
        i.debug = logging_on;
        Ok(FmiStatus::Ok)
    })
}

// ---- Creation and destruction (FMI 3.0 §2.3.1) ----

/// `fmi3InstantiateCoSimulation`: reads the scene from `resourcePath` and checks the token; null on
/// failure (logged). Event mode, early return and intermediate variables are not offered.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    instantiation_token: *const c_char,
    resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate_variables: *const Fmi3ValueReference,
    _n_required_intermediate_variables: usize,
    instance_environment: *mut c_void,
    log_message: Fmi3LogMessage,
    _intermediate_update: *mut c_void,
) -> *mut c_void {
    let made = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: FMI strings are NUL-terminated or null.
        let name = unsafe { text(instance_name) }.unwrap_or_default();
        let token = unsafe { text(instantiation_token) }.unwrap_or_default();
        let Some(resources) = (unsafe { text(resource_path) }) else {
            return Err(format!(
                "{name}: fmi3InstantiateCoSimulation: resourcePath is null"
            ));
        };
        if event_mode_used {
            return Err(format!(
                "{name}: fmi3InstantiateCoSimulation: this FMU has no event mode (hasEventMode=\"false\")"
            ));
        }
        let resources = PathBuf::from(resources.strip_prefix("file://").unwrap_or(&resources));
        let fmu = FmuInstance::instantiate(&name, &token, &resources)
            .map_err(|e| format!("{name}: fmi3InstantiateCoSimulation: {}", e.message))?;
        Ok(Instance {
            fmu,
            environment: instance_environment,
            log_message,
            debug: logging_on,
        })
    }));
    match made {
        Ok(Ok(inst)) => {
            inst.log(FmiStatus::Ok, "instantiated");
            Box::into_raw(Box::new(inst)) as *mut c_void
        }
        Ok(Err(message)) => {
            log_to(
                log_message,
                instance_environment,
                &message,
                FmiStatus::Error,
            );
            std::ptr::null_mut()
        }
        Err(payload) => {
            let message = format!(
                "fmi3InstantiateCoSimulation: internal fault ({})",
                panic_text(payload.as_ref())
            );
            log_to(
                log_message,
                instance_environment,
                &message,
                FmiStatus::Error,
            );
            std::ptr::null_mut()
        }
    }
}

/// `fmi3FreeInstance`.
#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(instance: *mut c_void) {
    if instance.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: made by `Box::into_raw` in fmi3InstantiateCoSimulation; freed once.
        drop(unsafe { Box::from_raw(instance as *mut Instance) });
    }));
}

// ---- Initialization, termination and reset ----

/// `fmi3EnterInitializationMode`: the scenes start at t = 0.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    instance: *mut c_void,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: bool,
    _stop_time: f64,
) -> Fmi3Status {
    with_instance(instance, "fmi3EnterInitializationMode", |i| {
        i.fmu.enter_initialization_mode(start_time)?;
        Ok(FmiStatus::Ok)
    })
}

/// `fmi3ExitInitializationMode`: builds the scene's particles and solver.
#[no_mangle]
pub unsafe extern "C" fn fmi3ExitInitializationMode(instance: *mut c_void) -> Fmi3Status {
    with_instance(instance, "fmi3ExitInitializationMode", |i| {
        i.fmu.exit_initialization_mode()?;
        if let Some(sim) = i.fmu.simulation() {
            let message = format!(
                "initialized: {} fluid particles, {} ghosts, passes {}",
                sim.fluid_particles(),
                sim.ghost_particles(),
                sim.passes().join(", ")
            );
            i.log(FmiStatus::Ok, &message);
        }
        Ok(FmiStatus::Ok)
    })
}

/// `fmi3EnterStepMode` (the FMU is in Step Mode after initialization already).
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterStepMode(instance: *mut c_void) -> Fmi3Status {
    with_instance(instance, "fmi3EnterStepMode", |i| {
        i.fmu.enter_step_mode()?;
        Ok(FmiStatus::Ok)
    })
}

/// `fmi3Terminate`.
#[no_mangle]
pub unsafe extern "C" fn fmi3Terminate(instance: *mut c_void) -> Fmi3Status {
    with_instance(instance, "fmi3Terminate", |i| {
        i.fmu.terminate()?;
        Ok(FmiStatus::Ok)
    })
}

/// `fmi3Reset`: as just instantiated.
#[no_mangle]
pub unsafe extern "C" fn fmi3Reset(instance: *mut c_void) -> Fmi3Status {
    with_instance(instance, "fmi3Reset", |i| {
        i.fmu.reset();
        Ok(FmiStatus::Ok)
    })
}

// ---- Getting and setting variable values ----

/// `fmi3GetFloat64`.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetFloat64(
    instance: *mut c_void,
    value_references: *const Fmi3ValueReference,
    n_value_references: usize,
    values: *mut f64,
    n_values: usize,
) -> Fmi3Status {
    with_instance(instance, "fmi3GetFloat64", |i| {
        // SAFETY: arrays of the given lengths (FMI 3.0 §2.2.6).
        let vrs = unsafe { input(value_references, n_value_references, "valueReferences") }?;
        let out = unsafe { output(values, n_values, "values") }?;
        i.fmu.get_float64(vrs, out)?;
        Ok(FmiStatus::Ok)
    })
}

/// `fmi3SetFloat64`, all or nothing.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetFloat64(
    instance: *mut c_void,
    value_references: *const Fmi3ValueReference,
    n_value_references: usize,
    values: *const f64,
    n_values: usize,
) -> Fmi3Status {
    with_instance(instance, "fmi3SetFloat64", |i| {
        // SAFETY: arrays of the given lengths.
        let vrs = unsafe { input(value_references, n_value_references, "valueReferences") }?;
        let xs = unsafe { input(values, n_values, "values") }?;
        i.fmu.set_float64(vrs, xs)?;
        Ok(FmiStatus::Ok)
    })
}

/// The answer for a variable type this FMU has none of: fine for an empty request.
fn no_variables_of(type_name: &str, call: &str, n: usize) -> Result<FmiStatus, FmiError> {
    if n == 0 {
        return Ok(FmiStatus::Ok);
    }
    Err(FmiError::error(format!(
        "{call}: this FMU has no {type_name} variables (every variable is Float64)"
    )))
}

/// Entry points that refuse: each answers `$answer(call name)` for a live instance.
macro_rules! refusing {
    ($($doc:expr, $name:ident($($arg:ident: $t:ty),*) => $answer:expr;)*) => {$(
        #[doc = $doc]
        #[no_mangle]
        pub unsafe extern "C" fn $name(instance: *mut c_void $(, $arg: $t)*) -> Fmi3Status {
            $(let _ = &$arg;)*
            with_instance(instance, stringify!($name), |_| ($answer)(stringify!($name)))
        }
    )*};
}

/// The getters and setters of the variable types this FMU has none of: `fmi3OK` for an empty
/// request, `fmi3Error` otherwise.
macro_rules! no_variables {
    ($($name:ident($($arg:ident: $t:ty),*) => $type_name:literal;)*) => {
        refusing! {$(
            concat!("`", stringify!($name), "`: this FMU has no ", $type_name, " variables."),
            $name(_value_references: *const Fmi3ValueReference, n_value_references: usize $(, $arg: $t)*)
                => |call| no_variables_of($type_name, call, n_value_references);
        )*}
    };
}

no_variables! {
    fmi3GetFloat32(values: *mut f32, n_values: usize) => "Float32";
    fmi3SetFloat32(values: *const f32, n_values: usize) => "Float32";
    fmi3GetInt8(values: *mut i8, n_values: usize) => "Int8";
    fmi3SetInt8(values: *const i8, n_values: usize) => "Int8";
    fmi3GetUInt8(values: *mut u8, n_values: usize) => "UInt8";
    fmi3SetUInt8(values: *const u8, n_values: usize) => "UInt8";
    fmi3GetInt16(values: *mut i16, n_values: usize) => "Int16";
    fmi3SetInt16(values: *const i16, n_values: usize) => "Int16";
    fmi3GetUInt16(values: *mut u16, n_values: usize) => "UInt16";
    fmi3SetUInt16(values: *const u16, n_values: usize) => "UInt16";
    fmi3GetInt32(values: *mut i32, n_values: usize) => "Int32";
    fmi3SetInt32(values: *const i32, n_values: usize) => "Int32";
    fmi3GetUInt32(values: *mut u32, n_values: usize) => "UInt32";
    fmi3SetUInt32(values: *const u32, n_values: usize) => "UInt32";
    fmi3GetInt64(values: *mut i64, n_values: usize) => "Int64";
    fmi3SetInt64(values: *const i64, n_values: usize) => "Int64";
    fmi3GetUInt64(values: *mut u64, n_values: usize) => "UInt64";
    fmi3SetUInt64(values: *const u64, n_values: usize) => "UInt64";
    fmi3GetBoolean(values: *mut bool, n_values: usize) => "Boolean";
    fmi3SetBoolean(values: *const bool, n_values: usize) => "Boolean";
    fmi3GetString(values: *mut *const c_char, n_values: usize) => "String";
    fmi3SetString(values: *const *const c_char, n_values: usize) => "String";
    fmi3GetBinary(value_sizes: *mut usize, values: *mut *const u8, n_values: usize) => "Binary";
    fmi3SetBinary(value_sizes: *const usize, values: *const *const u8, n_values: usize) => "Binary";
    fmi3GetClock(values: *mut bool) => "Clock";
    fmi3SetClock(values: *const bool) => "Clock";
}

// ---- Co-Simulation: the communication step ----

/// `fmi3DoStep`: to exactly `currentCommunicationPoint + communicationStepSize`; `fmi3Discard` with
/// `lastSuccessfulTime` = the step's start (and the state there) when a stability guard trips.
#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    instance: *mut c_void,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior_to_current_point: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> Fmi3Status {
    with_instance(instance, "fmi3DoStep", |i| {
        for flag in [event_handling_needed, terminate_simulation, early_return] {
            if !flag.is_null() {
                // SAFETY: a non-null out-argument of the master's.
                unsafe { *flag = false };
            }
        }
        let r = i
            .fmu
            .do_step(current_communication_point, communication_step_size)?;
        if !last_successful_time.is_null() {
            // SAFETY: a non-null out-argument of the master's.
            unsafe { *last_successful_time = r.last_successful_time };
        }
        i.log(r.status, &r.message);
        Ok(r.status)
    })
}

// ---- FMU state ----

/// `fmi3GetFMUState`: a new state, or the one `*FMUState` points to overwritten.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetFMUState(
    instance: *mut c_void,
    fmu_state: *mut *mut c_void,
) -> Fmi3Status {
    with_instance(instance, "fmi3GetFMUState", |i| {
        if fmu_state.is_null() {
            return Err(FmiError::error("FMUState is null"));
        }
        let state = i.fmu.get_state()?;
        // SAFETY: a non-null out-argument; a non-null value in it is a state this library made.
        unsafe {
            let old = *fmu_state as *mut FmuState;
            if old.is_null() {
                *fmu_state = Box::into_raw(Box::new(state)) as *mut c_void;
            } else {
                *old = state;
            }
        }
        Ok(FmiStatus::Ok)
    })
}

/// `fmi3SetFMUState`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetFMUState(
    instance: *mut c_void,
    fmu_state: *mut c_void,
) -> Fmi3Status {
    with_instance(instance, "fmi3SetFMUState", |i| {
        if fmu_state.is_null() {
            return Err(FmiError::error("FMUState is null"));
        }
        // SAFETY: a state this library made and the master has not freed.
        let state = unsafe { &*(fmu_state as *const FmuState) };
        i.fmu.set_state(state)?;
        Ok(FmiStatus::Ok)
    })
}

/// `fmi3FreeFMUState`: frees `*FMUState` and sets it to null.
#[no_mangle]
pub unsafe extern "C" fn fmi3FreeFMUState(
    instance: *mut c_void,
    fmu_state: *mut *mut c_void,
) -> Fmi3Status {
    with_instance(instance, "fmi3FreeFMUState", |_| {
        if fmu_state.is_null() {
            return Ok(FmiStatus::Ok);
        }
        // SAFETY: a state this library made, freed once (the pointer is nulled).
        unsafe {
            let p = *fmu_state as *mut FmuState;
            if !p.is_null() {
                drop(Box::from_raw(p));
            }
            *fmu_state = std::ptr::null_mut();
        }
        Ok(FmiStatus::Ok)
    })
}

fn state_bytes(i: &Instance, fmu_state: *mut c_void) -> Result<Vec<u8>, FmiError> {
    if fmu_state.is_null() {
        return Err(FmiError::error("FMUState is null"));
    }
    // SAFETY: a state this library made and the master has not freed.
    let state = unsafe { &*(fmu_state as *const FmuState) };
    i.fmu.serialize(state)
}

/// `fmi3SerializedFMUStateSize`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
    instance: *mut c_void,
    fmu_state: *mut c_void,
    size: *mut usize,
) -> Fmi3Status {
    with_instance(instance, "fmi3SerializedFMUStateSize", |i| {
        if size.is_null() {
            return Err(FmiError::error("size is null"));
        }
        let bytes = state_bytes(i, fmu_state)?;
        // SAFETY: a non-null out-argument.
        unsafe { *size = bytes.len() };
        Ok(FmiStatus::Ok)
    })
}

/// `fmi3SerializeFMUState`: the versioned snapshot bytes (the format of `ExportState`).
#[no_mangle]
pub unsafe extern "C" fn fmi3SerializeFMUState(
    instance: *mut c_void,
    fmu_state: *mut c_void,
    serialized_state: *mut u8,
    size: usize,
) -> Fmi3Status {
    with_instance(instance, "fmi3SerializeFMUState", |i| {
        let bytes = state_bytes(i, fmu_state)?;
        if bytes.len() != size {
            return Err(FmiError::error(format!(
                "size {size} is not the state's {} bytes (fmi3SerializedFMUStateSize)",
                bytes.len()
            )));
        }
        // SAFETY: room for `size` bytes.
        let out = unsafe { output(serialized_state, size, "serializedState") }?;
        out.copy_from_slice(&bytes);
        Ok(FmiStatus::Ok)
    })
}

/// `fmi3DeserializeFMUState`: a new state from bytes of `fmi3SerializeFMUState` (of this FMU's
/// scene, from any process).
#[no_mangle]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    instance: *mut c_void,
    serialized_state: *const u8,
    size: usize,
    fmu_state: *mut *mut c_void,
) -> Fmi3Status {
    with_instance(instance, "fmi3DeserializeFMUState", |i| {
        if fmu_state.is_null() {
            return Err(FmiError::error("FMUState is null"));
        }
        // SAFETY: `size` bytes.
        let bytes = unsafe { input(serialized_state, size, "serializedState") }?;
        let state = i.fmu.deserialize(bytes)?;
        // SAFETY: a non-null out-argument.
        unsafe { *fmu_state = Box::into_raw(Box::new(state)) as *mut c_void };
        Ok(FmiStatus::Ok)
    })
}

// ---- What this FMU does not offer: the functions exist, and say so ----

fn not_offered(call: &str, what: &str) -> Result<FmiStatus, FmiError> {
    Err(FmiError::error(format!(
        "{call}: not offered by this FMU ({what})"
    )))
}

/// The entry points of what this FMU does not offer.
macro_rules! not_offered {
    ($($name:ident($($arg:ident: $t:ty),*) => $what:literal;)*) => {
        refusing! {$(
            concat!("`", stringify!($name), "`: not offered (", $what, ")."),
            $name($($arg: $t),*) => |call| not_offered(call, $what);
        )*}
    };
}

not_offered! {
    fmi3GetNumberOfVariableDependencies(vr: Fmi3ValueReference, n: *mut usize)
        => "no dependency information beyond modelDescription.xml";
    fmi3GetVariableDependencies(dependent: Fmi3ValueReference, a: *mut usize, b: *mut Fmi3ValueReference,
        c: *mut usize, d: *mut c_int, n: usize) => "no dependency information beyond modelDescription.xml";
    fmi3GetDirectionalDerivative(u: *const Fmi3ValueReference, nu: usize, k: *const Fmi3ValueReference, nk: usize,
        seed: *const f64, ns: usize, s: *mut f64, nsens: usize) => "providesDirectionalDerivatives=\"false\"";
    fmi3GetAdjointDerivative(u: *const Fmi3ValueReference, nu: usize, k: *const Fmi3ValueReference, nk: usize,
        seed: *const f64, ns: usize, s: *mut f64, nsens: usize) => "providesAdjointDerivatives=\"false\"";
    fmi3EnterConfigurationMode() => "no structural parameters";
    fmi3ExitConfigurationMode() => "no structural parameters";
    fmi3GetIntervalDecimal(v: *const Fmi3ValueReference, n: usize, x: *mut f64, q: *mut c_int) => "no clocks";
    fmi3GetIntervalFraction(v: *const Fmi3ValueReference, n: usize, c: *mut u64, r: *mut u64, q: *mut c_int)
        => "no clocks";
    fmi3GetShiftDecimal(v: *const Fmi3ValueReference, n: usize, x: *mut f64) => "no clocks";
    fmi3GetShiftFraction(v: *const Fmi3ValueReference, n: usize, c: *mut u64, r: *mut u64) => "no clocks";
    fmi3SetIntervalDecimal(v: *const Fmi3ValueReference, n: usize, x: *const f64) => "no clocks";
    fmi3SetIntervalFraction(v: *const Fmi3ValueReference, n: usize, c: *const u64, r: *const u64) => "no clocks";
    fmi3SetShiftDecimal(v: *const Fmi3ValueReference, n: usize, x: *const f64) => "no clocks";
    fmi3SetShiftFraction(v: *const Fmi3ValueReference, n: usize, c: *const u64, r: *const u64) => "no clocks";
    fmi3EvaluateDiscreteStates() => "no event mode";
    fmi3UpdateDiscreteStates(a: *mut bool, b: *mut bool, c: *mut bool, d: *mut bool, e: *mut bool, t: *mut f64)
        => "no event mode";
    fmi3EnterEventMode() => "no event mode";
    fmi3GetOutputDerivatives(v: *const Fmi3ValueReference, n: usize, o: *const i32, x: *mut f64, nx: usize)
        => "maxOutputDerivativeOrder is 0";
    fmi3EnterContinuousTimeMode() => "Co-Simulation only, no Model Exchange";
    fmi3CompletedIntegratorStep(p: bool, e: *mut bool, t: *mut bool) => "Co-Simulation only, no Model Exchange";
    fmi3SetTime(t: f64) => "Co-Simulation only, no Model Exchange";
    fmi3SetContinuousStates(x: *const f64, n: usize) => "Co-Simulation only, no Model Exchange";
    fmi3GetContinuousStateDerivatives(x: *mut f64, n: usize) => "Co-Simulation only, no Model Exchange";
    fmi3GetEventIndicators(x: *mut f64, n: usize) => "Co-Simulation only, no Model Exchange";
    fmi3GetContinuousStates(x: *mut f64, n: usize) => "Co-Simulation only, no Model Exchange";
    fmi3GetNominalsOfContinuousStates(x: *mut f64, n: usize) => "Co-Simulation only, no Model Exchange";
    fmi3GetNumberOfEventIndicators(n: *mut usize) => "Co-Simulation only, no Model Exchange";
    fmi3GetNumberOfContinuousStates(n: *mut usize) => "Co-Simulation only, no Model Exchange";
    fmi3ActivateModelPartition(clock: Fmi3ValueReference, t: f64) => "Co-Simulation only, no Scheduled Execution";
}

/// `fmi3InstantiateModelExchange`: this FMU is Co-Simulation only (null, logged).
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: Fmi3LogMessage,
) -> *mut c_void {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        log_to(
            log_message,
            instance_environment,
            "fmi3InstantiateModelExchange: this FMU is Co-Simulation only",
            FmiStatus::Error,
        )
    }));
    std::ptr::null_mut()
}

/// `fmi3InstantiateScheduledExecution`: this FMU is Co-Simulation only (null, logged).
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: Fmi3LogMessage,
    _clock_update: *mut c_void,
    _lock_preemption: *mut c_void,
    _unlock_preemption: *mut c_void,
) -> *mut c_void {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        log_to(
            log_message,
            instance_environment,
            "fmi3InstantiateScheduledExecution: this FMU is Co-Simulation only",
            FmiStatus::Error,
        )
    }));
    std::ptr::null_mut()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_null_instance_is_an_error_not_a_crash() {
        // SAFETY: null is the case under test.
        unsafe {
            assert_eq!(fmi3Terminate(std::ptr::null_mut()), ERROR);
            assert_eq!(
                fmi3DoStep(
                    std::ptr::null_mut(),
                    0.0,
                    0.1,
                    false,
                    std::ptr::null_mut(),
                    std::ptr::null_mut(),
                    std::ptr::null_mut(),
                    std::ptr::null_mut()
                ),
                ERROR
            );
            fmi3FreeInstance(std::ptr::null_mut());
        }
    }
}
