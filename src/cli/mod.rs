//! One module per subcommand: each has `Args` (clap) and
//! `run(args) -> anyhow::Result<i32>` returning the exit status.

pub(crate) mod audit;
pub(crate) mod config;
pub(crate) mod diff;
pub(crate) mod evaluate;
pub(crate) mod experiment;
pub(crate) mod export;
pub(crate) mod ingest;
pub(crate) mod replay;
pub(crate) mod report;
pub(crate) mod simulate;
pub(crate) mod trend;

/// Standard output was closed by its reader (`radalign config --defaults |
/// head`): the command ends quietly, as a filter should.
#[derive(Debug, thiserror::Error)]
#[error("standard output: {0}")]
pub(crate) struct StdoutClosed(#[source] pub std::io::Error);

/// Writes `text` to standard output. A closed pipe is a `StdoutClosed`
/// error (ended quietly by `main`), never the panic of `print!`.
pub(crate) fn out(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut o = std::io::stdout().lock();
    o.write_all(text.as_bytes())
        .and_then(|()| o.flush())
        .map_err(|e| {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                anyhow::Error::new(StdoutClosed(e))
            } else {
                anyhow::Error::new(e).context("writing to standard output")
            }
        })
}
