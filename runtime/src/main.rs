fn main() -> std::process::ExitCode {
    robovln_runtime::cli::main()
}
