fn main() {
    std::process::exit(crowdspec::cli::main_with_args(std::env::args_os()));
}
