//! `omnifuzz-plant`: the plant of an omnifuzz loop, run by hand (`--help` for its flags).

fn main() -> std::process::ExitCode {
    omnifuzz::commands::shim::shim_main(omnifuzz_common::mode::Role::Plant)
}
