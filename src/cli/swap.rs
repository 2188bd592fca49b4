//! `asom swap-model`: tell running recognizers to serve another model without stopping.
//!
//! The file is checked here first (a model that does not load is not sent), then sent as the
//! payload of a query to each recognizer's swap-model queryable; without `--model` the query
//! is empty and each recognizer reads its own `--model` file again (as SIGHUP does). Every
//! recognizer answers for itself: the model it serves now, or why it kept the old one.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use asom_link::{KeyArgs, Role, ZenohArgs};
use asom_proto::{decode, ModelSwap, WireFormat};
use clap::Args;

#[derive(Args, Clone, Debug)]
pub struct SwapModelArgs {
    /// The model file to serve (from `asom train`), sent to the recognizers. Without it, each
    /// recognizer reads its own `--model` file again (replaced in place).
    #[arg(long, short)]
    pub model: Option<PathBuf>,
    /// Only this recognizer (its `--id`). Default: every recognizer under the key prefix.
    #[arg(long)]
    pub recognizer: Option<String>,
    /// Seconds to wait for the answers (a recognizer loads and checks the model first).
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f64,
    #[command(flatten)]
    pub keys: KeyArgs,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// Sends the swap; prints every recognizer's answer as a JSON array, and fails if any refused
/// or none answered.
pub fn run(args: &SwapModelArgs) -> Result<()> {
    anyhow::ensure!(args.timeout.is_finite() && args.timeout > 0.0, "--timeout {}: give seconds > 0", args.timeout);
    let keys = args.keys.keys()?;
    let key = match &args.recognizer {
        Some(id) => {
            asom_proto::Keys::check_id(id)?;
            keys.recognizer_swap(id)
        }
        None => keys.all_recognizer_swap(),
    };
    let payload = match &args.model {
        Some(path) => {
            let (_, id) = asom_model::Pipeline::load_with_id(path).with_context(|| format!("{} is not a model this version can serve", path.display()))?;
            eprintln!("sending {} (model id {id:#x})", path.display());
            std::fs::read(path).with_context(|| format!("reading {}", path.display()))?
        }
        None => Vec::new(),
    };
    let (swapped, refused) = asom_link::runtime(2)?.block_on(ask(args, &key, payload))?;
    super::print_json(&swapped)?;
    for why in &refused {
        eprintln!("refused: {why}");
    }
    anyhow::ensure!(refused.is_empty(), "{} of {} recognizers kept their old model", refused.len(), refused.len() + swapped.len());
    anyhow::ensure!(!swapped.is_empty(), "no recognizer answered on {key} within {} s", args.timeout);
    Ok(())
}

/// The answers to one swap query: the swaps made, and the refusals (with who refused).
async fn ask(args: &SwapModelArgs, key: &str, payload: Vec<u8>) -> Result<(Vec<ModelSwap>, Vec<String>)> {
    let session = zenoh::open(args.zenoh.config(Role::Client)?).await.map_err(|e| anyhow!("opening Zenoh: {e}"))?;
    let until = Instant::now() + Duration::from_secs_f64(args.timeout);
    let (mut swapped, mut refused) = (Vec::new(), Vec::new());
    // A freshly opened session may not have learnt of the recognizers yet: a query that meets
    // no queryable changed nothing, so it is sent again until one answers.
    while swapped.is_empty() && refused.is_empty() && Instant::now() < until {
        let replies = session
            .get(key)
            .payload(payload.clone())
            .target(zenoh::query::QueryTarget::All)
            .timeout(until.saturating_duration_since(Instant::now()))
            .await
            .map_err(|e| anyhow!("querying {key}: {e}"))?;
        while let Ok(reply) = replies.recv_async().await {
            match reply.result() {
                Ok(sample) => match decode::<ModelSwap>(&sample.payload().to_bytes(), WireFormat::Json) {
                    Ok(swap) => swapped.push(swap),
                    Err(e) => refused.push(format!("{}: undecodable answer: {e}", sample.key_expr())),
                },
                Err(e) => refused.push(e.payload().try_to_string().map(|s| s.into_owned()).unwrap_or_else(|_| "an undecodable error".into())),
            }
        }
        if swapped.is_empty() && refused.is_empty() {
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }
    session.close().await.map_err(|e| anyhow!("closing Zenoh: {e}"))?;
    Ok((swapped, refused))
}
