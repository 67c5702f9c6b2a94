fn main() {
    std::process::exit(bpmcal::cli::main());
}
