//! granstudy command line (thin: parse, call the library, map errors to exit codes).
fn main() {
    eprintln!("granstudy: not built yet");
    std::process::exit(2);
}
