//! The `aurasense` binary: see the `aurasense_cli` library.

fn main() -> std::process::ExitCode {
    aurasense_cli::main()
}
