//! granstudy command line (thin: parse, call the library, map errors to exit codes).
fn main() {
    std::process::exit(granstudy::cli::main());
}
