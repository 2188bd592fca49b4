//! `asom router`: a Zenoh router for a site without `zenohd` installed (the same protocol;
//! `zenohd` with `deploy/zenoh/router.json5` adds TLS, passwords and access control from its
//! config file, and so does this with `--zenoh-config`). By default it listens on
//! tcp/127.0.0.1:7447 only, multicast scouting off.

use anyhow::{anyhow, Result};
use asom_link::{Role, ZenohArgs, ZenohMode};
use clap::Args;
use tracing::info;

#[derive(Args, Clone, Debug)]
pub struct RouterArgs {
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

pub fn run(args: &RouterArgs) -> Result<()> {
    let mut zenoh = args.zenoh.clone();
    zenoh.zenoh_mode.get_or_insert(ZenohMode::Router);
    let config = zenoh.config(Role::Server)?;
    let listen = config.get_json("listen/endpoints").unwrap_or_default();
    let rt = asom_link::runtime(2)?;
    rt.block_on(async {
        let session = zenoh::open(config).await.map_err(|e| anyhow!("opening the Zenoh router: {e}"))?;
        info!(listen, "router up");
        eprintln!("asom router: listening on {listen}");
        asom_link::wait_for_signal().await;
        session.close().await.map_err(|e| anyhow!("closing the router: {e}"))?;
        Ok(())
    })
}
