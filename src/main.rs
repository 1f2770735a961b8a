//! The slidemap binary: parse, run, and print any error as one line (or,
//! with `--json`, as one JSON object with the message and its kind).

use clap::Parser;

mod cli;

fn main() {
    cli::catch_interrupts();
    // Arguments need not be UTF-8 (paths): clap names a bad one.
    let json = std::env::args_os().skip(1).any(|a| a == "--json");
    let cli = match cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            e.exit()
        }
        Err(e) if e.kind() == clap::error::ErrorKind::InvalidUtf8 => {
            let args: Vec<_> = std::env::args_os().collect();
            fail(json, "usage", &cli::not_text(&args), 2)
        }
        Err(e) => fail(json, "usage", &cli::usage_message(&e.to_string()), 2),
    };
    if let Err(e) = cli::run(cli) {
        // A cause that its context already quotes (as some libraries'
        // errors quote their source) is said once.
        let mut chain: Vec<String> = Vec::new();
        for cause in e.chain().map(|c| c.to_string()) {
            if !chain.last().is_some_and(|l| l.contains(&cause)) {
                chain.push(cause);
            }
        }
        let kind = cli::error_kind(&e);
        // The library names settings in backticks; here they are flags.
        let message = match kind {
            "interrupted" => cli::interrupted_message(&e),
            _ => cli::flags(&format!("error: {}", chain.join(": "))),
        };
        fail(json, kind, &message, cli::exit_code(kind));
    }
}

/// Reports an error on stderr (as JSON on stdout with `--json`) and exits.
fn fail(json: bool, kind: &str, message: &str, code: i32) -> ! {
    if json {
        let text = message.strip_prefix("error: ").unwrap_or(message);
        println!("{}", serde_json::json!({ "error": text, "kind": kind }));
    }
    eprintln!("{message}");
    std::process::exit(code);
}
