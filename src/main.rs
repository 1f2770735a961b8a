//! The slidemap binary: parse, run, and print any error as one line.

use clap::Parser;

fn main() {
    let cli = slidemap::cli::Cli::parse();
    if let Err(e) = slidemap::cli::run(cli) {
        let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
        eprintln!("error: {}", chain.join(": "));
        std::process::exit(1);
    }
}
