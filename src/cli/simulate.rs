//! `radalign simulate`: runs a scenario file through the simulator and
//! writes DIR/recording.mcap, DIR/truth.json, DIR/truth_tracks.parquet;
//! with `--format asterix-*` the recording is ASTERIX instead (CAT048
//! plots, CAT034 north markers), with the DIR/sensors.json and
//! DIR/asterix_map.json its ingest needs. Argument handling only; the
//! simulation lives in `radalign::sim`, the encoding in
//! `radalign::ingest::asterix`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use radalign::ingest::asterix::framing::{write_recording, Framing};
use radalign::ingest::asterix::transcode::transcode_mcap;
use radalign::sim::{self, Scenario};

#[derive(clap::Args)]
pub(crate) struct Args {
    /// Scenario file (JSON, schemas/scenario.schema.json).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Simulate this many seconds instead of the scenario's duration.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Recording format: `mcap` (JSON plots, recording.mcap), or ASTERIX
    /// CAT048 + CAT034 as `asterix-ast` (raw data blocks, recording.ast),
    /// `asterix-pcap` (recording.pcap), `asterix-pcapng`
    /// (recording.pcapng) or `asterix-mcap` (radalign.Asterix channels,
    /// recording.mcap); ASTERIX formats also write sensors.json and
    /// asterix_map.json for `ingest --sensors ... --asterix-map ...`.
    #[arg(long, default_value = "mcap")]
    pub format: String,
}

/// The ASTERIX framing and file name of a `--format` value; `None` for
/// the JSON MCAP recording.
fn asterix_format(format: &str) -> anyhow::Result<Option<(Framing, &'static str)>> {
    Ok(match format {
        "mcap" => None,
        "asterix-ast" => Some((Framing::Raw, "recording.ast")),
        "asterix-pcap" => Some((Framing::Pcap, "recording.pcap")),
        "asterix-pcapng" => Some((Framing::Pcapng, "recording.pcapng")),
        "asterix-mcap" => Some((Framing::Mcap, sim::RECORDING_FILE)),
        other => anyhow::bail!(
            "--format {other:?}: expected mcap, asterix-ast, asterix-pcap, asterix-pcapng or asterix-mcap"
        ),
    })
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    let asterix = asterix_format(&args.format)?;
    let text = std::fs::read_to_string(&args.scenario)
        .with_context(|| format!("reading scenario {}", args.scenario.display()))?;
    let scenario = Scenario::from_json(&text)
        .with_context(|| format!("scenario {}", args.scenario.display()))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let clock = Instant::now();
    let s = sim::simulate(&scenario, &args.out, args.duration_s)?;
    if let Some((framing, name)) = asterix {
        write_asterix(&args.out, framing, name)?;
    }
    let wall = clock.elapsed().as_secs_f64();
    eprintln!(
        "simulate: {:.0} s simulated, {} target plots + {} clutter in {} messages, \
         {} aircraft, {} truth rows; {:.1} s wall, {:.0} plots/s",
        s.duration_s,
        s.plots,
        s.clutter,
        s.messages,
        s.targets,
        s.truth_rows,
        wall,
        (s.plots + s.clutter) as f64 / wall.max(1e-9)
    );
    Ok(0)
}

/// Re-encodes the simulator's JSON recording as ASTERIX in `framing`,
/// writes the sensors and SAC/SIC map files next to it, and removes the
/// JSON recording (unless it is replaced in place by the MCAP framing).
fn write_asterix(out: &Path, framing: Framing, name: &str) -> anyhow::Result<()> {
    let json_path = out.join(sim::RECORDING_FILE);
    let bytes =
        std::fs::read(&json_path).with_context(|| format!("reading {}", json_path.display()))?;
    let t = transcode_mcap(&bytes).with_context(|| format!("{}", json_path.display()))?;
    drop(bytes);
    let path = out.join(name);
    write_recording(&path, framing, &t.datagrams)
        .with_context(|| format!("writing {}", path.display()))?;
    let mut sensors = serde_json::to_vec_pretty(&t.sensors)?;
    sensors.push(b'\n');
    let sp = out.join("sensors.json");
    radalign::util::write_atomic(&sp, &sensors)
        .with_context(|| format!("writing {}", sp.display()))?;
    let mp = out.join("asterix_map.json");
    radalign::util::write_atomic(&mp, format!("{}\n", t.map.to_json()).as_bytes())
        .with_context(|| format!("writing {}", mp.display()))?;
    if framing != Framing::Mcap {
        std::fs::remove_file(&json_path)
            .with_context(|| format!("removing {}", json_path.display()))?;
    }
    eprintln!(
        "simulate: ASTERIX {name}: {} CAT048 plots in {} datagrams; sensors.json, asterix_map.json",
        t.plots,
        t.datagrams.len()
    );
    if framing == Framing::Raw {
        if let Some(d) = t.datagrams.first() {
            let date = radalign::store::layout::date_of_day(
                radalign::store::layout::day_of_time_ns(d.time_ns),
            );
            eprintln!("simulate: {name} has no capture times: ingest it with --date {date}");
        }
    }
    if t.not_encodable > 0 {
        eprintln!(
            "simulate: warning: {} plot(s) CAT048 cannot carry were left out of {name}, the first: {}",
            t.not_encodable,
            t.first_not_encodable.as_deref().unwrap_or("")
        );
    }
    if t.elevations_dropped > 0 {
        eprintln!(
            "simulate: warning: {} plot(s) lost their elevation (CAT048 carries none)",
            t.elevations_dropped
        );
    }
    Ok(())
}
