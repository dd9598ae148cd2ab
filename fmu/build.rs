//! Link flags of the FMU library.

fn main() {
    // The engine's rayon pool and thread-local destructors live in this library: FMI masters
    // dlclose an FMU's library when they are done with it, and unmapping code that pool threads
    // still sleep in would crash the process. `-z nodelete` keeps the library mapped until exit.
    println!("cargo:rustc-cdylib-link-arg=-Wl,-z,nodelete");
}
