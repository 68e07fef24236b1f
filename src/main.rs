//! The `e2e-steer` command: one binary for the car, replay and tools.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
