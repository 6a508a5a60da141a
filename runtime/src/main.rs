// Counting every allocation lets the controller prove its loop makes none after warm-up.
#[global_allocator]
static ALLOCATOR: robovln_runtime::alloc_count::CountingAllocator =
    robovln_runtime::alloc_count::CountingAllocator;

fn main() -> std::process::ExitCode {
    robovln_runtime::cli::main()
}
