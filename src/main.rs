fn main() {
    // Rust ignores SIGPIPE, so writing to a closed pipe (`crowdspec compile F | head`) fails
    // with an error that `println!` turns into a panic; the default action ends the process
    // quietly, as other command-line tools do.
    #[cfg(unix)]
    // SAFETY: called first, before any other thread exists; SIG_DFL is a valid action.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    std::process::exit(crowdspec::cli::main_with_args(std::env::args_os()));
}
