//! `brewster master`, `slave`, `cluster` and `tls-cert`: the farm's command lines over
//! `brewster-farm`. The master renders through the same run loop as `brewster render`,
//! with the farm behind the [`Fields`] trait, so its files are byte-identical.

use crate::{run, Fields, RenderArgs, RunMode};
use anyhow::{bail, Context, Result};
use brewster_farm::{Master, MasterConfig, SlaveConfig};
use brewster_math::View;
use brewster_protocol::JobOptions;
use brewster_render::Frame;
use brewster_scene::Scene;
use clap::Args;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `brewster master`.
#[derive(Args, Clone, Debug)]
pub(crate) struct MasterArgs {
    /// Address to listen on for slaves (loopback by default; any other address needs a
    /// token, and TLS or --insecure).
    #[arg(long, default_value = "127.0.0.1:7878")]
    pub listen: SocketAddr,
    #[command(flatten)]
    pub farm: FarmArgs,
    #[command(flatten)]
    pub render: RenderArgs,
}

/// Options shared by master and cluster.
#[derive(Args, Clone, Debug)]
pub(crate) struct FarmArgs {
    /// File holding the shared secret slaves must prove they know.
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// Slaves to wait for before the first frame.
    #[arg(long, default_value_t = 1)]
    pub min_slaves: usize,
    /// TLS certificate (PEM) the master presents.
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// TLS private key (PEM).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Allow plain TCP off loopback (scans then cross the network in clear).
    #[arg(long)]
    pub insecure: bool,
    /// Seconds of silence after which a slave is lost and its work re-issued.
    #[arg(long, default_value_t = 10.0, hide = true)]
    pub heartbeat_timeout: f64,
    /// Seconds to wait for a slave when none is connected.
    #[arg(long, default_value_t = 600.0)]
    pub slave_wait: f64,
    /// How frames are shared: `auto` (an animation whose data fits each slave's memory
    /// shared among slave groups by predicted makespan — a group of one renders whole
    /// frames, a larger one cuts each of its frames among its members; a lone frame cut
    /// into regions), `regions` (every frame cut among all slaves) or `frames` (whole
    /// frames, one slave each).
    #[arg(long, value_enum, default_value_t = SplitFlag::Auto)]
    pub split: SplitFlag,
}

/// `--split`: [`brewster_farm::Split`] on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum SplitFlag {
    Auto,
    Regions,
    Frames,
}

impl From<SplitFlag> for brewster_farm::Split {
    fn from(s: SplitFlag) -> Self {
        match s {
            SplitFlag::Auto => brewster_farm::Split::Auto,
            SplitFlag::Regions => brewster_farm::Split::Regions,
            SplitFlag::Frames => brewster_farm::Split::Frames,
        }
    }
}

/// `brewster slave`.
#[derive(Args, Clone, Debug)]
pub(crate) struct SlaveArgs {
    /// The master, HOST:PORT.
    #[arg(long, value_name = "HOST:PORT")]
    pub connect: String,
    /// File holding the shared secret.
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// Render threads (default: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// MiB of shipped volume data this slave may hold.
    #[arg(long, value_name = "MIB", default_value_t = 2048)]
    pub memory_mb: u64,
    /// Trust this certificate (PEM) and talk TLS to the master.
    #[arg(long, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
    /// Allow plain TCP to a master off loopback.
    #[arg(long)]
    pub insecure: bool,
    /// Test option: make this slave F times slower by sleeping (F − 1)× each job's
    /// compute time.
    #[arg(long, default_value_t = 1.0, hide = true)]
    pub slowdown: f64,
    /// Test option: fail every job after the first N.
    #[arg(long, value_name = "N", hide = true)]
    pub fail_after: Option<u64>,
    /// Give up after this many failed connection attempts in a row (default: never).
    #[arg(long, hide = true)]
    pub max_attempts: Option<u32>,
    /// Seconds of silence after which the master is taken for gone.
    #[arg(long, default_value_t = 10.0, hide = true)]
    pub heartbeat_timeout: f64,
}

/// `brewster cluster`.
#[derive(Args, Clone, Debug)]
pub(crate) struct ClusterArgs {
    /// Slave processes to start on this machine.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub slaves: u32,
    /// Render threads per slave (default: one per core).
    #[arg(long, default_value_t = 0)]
    pub slave_threads: usize,
    /// MiB of shipped volume data each slave may hold.
    #[arg(long, default_value_t = 2048)]
    pub slave_memory_mb: u64,
    /// Test option: per-slave slowdown factors, comma-separated.
    #[arg(long, value_delimiter = ',', hide = true)]
    pub slowdown: Vec<f64>,
    /// Test option: every slave fails every job after its first N.
    #[arg(long, value_name = "N", hide = true)]
    pub slave_fail_after: Option<u64>,
    #[command(flatten)]
    pub farm: FarmArgs,
    #[command(flatten)]
    pub render: RenderArgs,
}

/// `brewster tls-cert`.
#[derive(Args, Clone, Debug)]
pub(crate) struct TlsCertArgs {
    /// Directory for `cert.pem` (give it to slaves as --tls-ca) and `key.pem`.
    #[arg(long, value_name = "DIR")]
    pub out_dir: PathBuf,
    /// Host names and addresses slaves will use to reach the master.
    #[arg(long = "name", value_name = "HOST", required = true)]
    pub names: Vec<String>,
}

/// Read a token file: its bytes without trailing white space; never empty.
pub(crate) fn token(path: Option<&Path>) -> Result<Vec<u8>> {
    let Some(p) = path else { return Ok(Vec::new()) };
    let mut t =
        std::fs::read(p).with_context(|| format!("{}: cannot read the token file", p.display()))?;
    while t.last().is_some_and(|b| b.is_ascii_whitespace()) {
        t.pop();
    }
    if t.is_empty() {
        bail!("{}: the token file is empty", p.display());
    }
    Ok(t)
}

pub(crate) fn master_config(
    listen: SocketAddr,
    farm: &FarmArgs,
    render: &RenderArgs,
) -> Result<MasterConfig> {
    crate::check_block_slices(render)?;
    Ok(MasterConfig {
        listen,
        token: token(farm.token_file.as_deref())?,
        tls: farm.tls_cert.clone().zip(farm.tls_key.clone()),
        insecure: farm.insecure,
        min_slaves: farm.min_slaves.max(1),
        heartbeat_timeout: secs(farm.heartbeat_timeout, "--heartbeat-timeout")?,
        slave_wait: secs(farm.slave_wait, "--slave-wait")?,
        options: JobOptions {
            memory_budget: None,
            block_slices: render.block_slices,
            no_bsp: render.no_bsp,
        },
        split: farm.split.into(),
    })
}

fn secs(s: f64, flag: &str) -> Result<Duration> {
    if !(s.is_finite() && s > 0.0) {
        bail!("{flag} {s}: must be a positive number of seconds");
    }
    Ok(Duration::from_secs_f64(s))
}

/// The farm behind the run loop.
pub(crate) struct Farm(pub(crate) Master);

impl Fields for Farm {
    fn render(
        &mut self,
        scene: &Scene,
        views: &dyn Fn(&Scene) -> Result<Vec<View>, String>,
        names: &[String],
    ) -> Result<Vec<Frame>> {
        Ok(self.0.render_fields(scene, views, names)?)
    }

    /// Eight frames per slave (whole frames go to slaves in consecutive runs), within
    /// 256 MiB of frames in flight.
    fn batch(&self, pixels: u64) -> usize {
        // The master holds the pictures of the frames in flight and of those finished
        // before an earlier one (colour, coverage, depth and cost: 24 bytes a pixel,
        // twice for stereo pairs): eight frames a slave within 1 GiB of them, but never
        // fewer than four a slave, so that whole frames and slave groups keep every slave
        // busy however large the frames, with few batch ends (each waits for its last
        // frame).
        let slaves = self.0.planned_slaves();
        let fit = ((1u64 << 30) / (pixels.max(1) * 48)) as usize;
        (8 * slaves).min(fit.max(4 * slaves))
    }

    fn render_batch(
        &mut self,
        items: &[brewster_farm::FrameItem<'_>],
        deliver: &mut dyn FnMut(usize, Vec<Frame>),
    ) -> Result<()> {
        Ok(self.0.render_frames(items, deliver)?)
    }

    fn progress_note(&self) -> Option<String> {
        let r = self.0.report();
        let busy: f64 = r.slaves.iter().map(|s| s.busy_s).sum::<f64>().max(1e-9);
        Some(
            r.slaves
                .iter()
                .map(|s| {
                    format!(
                        "slave {}: {:.0}% busy, {:.1} MiB",
                        s.id,
                        100.0 * s.busy_s / busy,
                        s.bytes_received as f64 / (1 << 20) as f64
                    )
                })
                .collect::<Vec<_>>()
                .join("; "),
        )
    }

    fn stats(&self) -> Option<serde_json::Value> {
        serde_json::to_value(self.0.report()).ok()
    }

    fn mode(&self) -> &'static str {
        "farm"
    }

    fn set_preview(&mut self, p: std::sync::Arc<brewster_preview::Preview>) {
        self.0.set_preview(p);
    }

    fn forget_frames(&mut self, keep: usize) {
        self.0.forget_fields(keep);
    }
}

pub(crate) fn master(args: MasterArgs) -> Result<()> {
    let cfg = master_config(args.listen, &args.farm, &args.render)?;
    let master = Master::start(cfg)?;
    // The bound address on stderr, for scripts that listen on port 0.
    eprintln!("brewster: master listening on {}", master.local_addr());
    run_farm(&args.render, master)
}

/// Render through the farm with the run loop of `brewster render` (a restart skips the
/// frames already finished), then stop the slaves.
fn run_farm(render: &RenderArgs, master: Master) -> Result<()> {
    let mut farm = Farm(master);
    let result = run(
        render,
        &mut farm,
        RunMode {
            resume: true,
            ..RunMode::default()
        },
    );
    farm.0.shutdown();
    result
}

pub(crate) fn slave(args: SlaveArgs) -> Result<()> {
    let cfg = SlaveConfig {
        connect: args.connect.clone(),
        token: token(args.token_file.as_deref())?,
        threads: args.threads,
        memory_bytes: args.memory_mb.max(1).saturating_mul(1 << 20),
        tls_ca: args.tls_ca.clone(),
        insecure: args.insecure,
        slowdown: args.slowdown,
        fail_after: args.fail_after,
        max_attempts: args.max_attempts,
        heartbeat_timeout: secs(args.heartbeat_timeout, "--heartbeat-timeout")?,
    };
    brewster_farm::run_slave(cfg).with_context(|| format!("slave of {}", args.connect))
}

/// Child processes killed when dropped (a cluster never leaves slaves behind).
pub(crate) struct Children(Vec<Child>);

impl Drop for Children {
    fn drop(&mut self) {
        let deadline = Instant::now() + Duration::from_secs(3);
        for c in &mut self.0 {
            // Slaves exit on the master's Shutdown; give them a moment, then kill.
            while Instant::now() < deadline {
                match c.try_wait() {
                    Ok(Some(_)) | Err(_) => break,
                    Ok(None) => std::thread::sleep(Duration::from_millis(20)), // polling a child's exit
                }
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub(crate) fn cluster(args: ClusterArgs) -> Result<()> {
    let local = LocalFarm::start(&args, &args.render)?;
    let result = run_farm(&args.render, local.master);
    drop(local.children);
    result
}

/// A master on loopback with slave processes of this executable, as `cluster` starts
/// them (and `view --slaves`): the children are killed when dropped, the token's
/// directory removed.
pub(crate) struct LocalFarm {
    pub(crate) master: Master,
    pub(crate) children: Children,
    pub(crate) token_dir: tempfile::TempDir,
}

impl LocalFarm {
    pub(crate) fn start(args: &ClusterArgs, render: &RenderArgs) -> Result<LocalFarm> {
        let dir = tempfile::tempdir().context("cannot make a directory for the cluster's token")?;
        let token_file = match &args.farm.token_file {
            Some(t) => t.clone(),
            None => {
                let mut t = [0u8; 32];
                getrandom::getrandom(&mut t)
                    .map_err(|e| anyhow::anyhow!("no random numbers: {e}"))?;
                let hex: String = t.iter().map(|b| format!("{b:02x}")).collect();
                let f = dir.path().join("token");
                brewster_output::write_private(&f, hex.as_bytes())?;
                f
            }
        };
        let mut farm_args = args.farm.clone();
        farm_args.token_file = Some(token_file.clone());
        farm_args.min_slaves = farm_args.min_slaves.max(args.slaves as usize);
        let listen = SocketAddr::from(([127, 0, 0, 1], 0));
        let cfg = master_config(listen, &farm_args, render)?;
        let master = Master::start(cfg)?;
        let addr = master.local_addr();
        let exe = std::env::current_exe().context("cannot find the brewster executable")?;
        let mut children = Children(Vec::new());
        for i in 0..args.slaves as usize {
            let mut cmd = Command::new(&exe);
            cmd.arg("slave")
                .arg("--connect")
                .arg(addr.to_string())
                .arg("--token-file")
                .arg(&token_file)
                .arg("--threads")
                .arg(args.slave_threads.to_string())
                .arg("--memory-mb")
                .arg(args.slave_memory_mb.to_string())
                .arg("--max-attempts")
                .arg("5")
                .arg("--heartbeat-timeout")
                .arg(args.farm.heartbeat_timeout.to_string())
                .stdin(Stdio::null());
            if let Some(f) = args.slowdown.get(i) {
                cmd.arg("--slowdown").arg(f.to_string());
            }
            if let Some(n) = args.slave_fail_after {
                cmd.arg("--fail-after").arg(n.to_string());
            }
            let child = cmd
                .spawn()
                .with_context(|| format!("cannot start slave {i} ({})", exe.display()))?;
            children.0.push(child);
        }
        tracing::info!(slaves = args.slaves, %addr, "cluster started");
        Ok(LocalFarm {
            master,
            children,
            token_dir: dir,
        })
    }
}

pub(crate) fn tls_cert(args: TlsCertArgs) -> Result<()> {
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("{}: cannot create the directory", args.out_dir.display()))?;
    let (cert, key) = brewster_protocol::tls::self_signed(&args.names)?;
    let (c, k) = (args.out_dir.join("cert.pem"), args.out_dir.join("key.pem"));
    brewster_output::write_atomic(&c, cert.as_bytes())?;
    brewster_output::write_private(&k, key.as_bytes())?;
    println!("{}\n{}", c.display(), k.display());
    Ok(())
}
