//! What the closed-loop dump examples (need_dump, set_dump, route_dump) share: their arguments, the
//! provider, a stdout that a closed pipe ends quietly, and the loop over trials.

use gmipc_eval::runner::{StepView, run_trial_with};
use gmipc_ipc::{Provider, ProviderKind};
use gmipc_sim::{Scenario, Scene, Simulator};
use gpu_kernels::Compute;
use shared_types::config::{ComputePolicy, Config};
use std::io::Write;

pub struct Dump {
    pub config: Config,
    provider: Provider,
    scenario: Scenario,
    seeds: std::ops::Range<u64>,
    out: std::io::BufWriter<std::io::StdoutLock<'static>>,
}

impl Dump {
    /// `MODEL SCENARIO FIRST_SEED TRIALS [CONFIG]` from the command line; exits 2 naming the bad
    /// argument, 1 when the model does not load.
    #[allow(dead_code)]
    pub fn from_args(name: &str) -> Dump {
        Self::parse(name, std::env::args().skip(1).collect())
    }

    /// `MODEL SCENARIO FIRST_SEED TRIALS` only, for an example that reads more arguments of its
    /// own after them (no CONFIG: the default config).
    #[allow(dead_code)]
    pub fn from_first_four_args(name: &str) -> Dump {
        Self::parse(name, std::env::args().skip(1).take(4).collect())
    }

    #[allow(dead_code)]
    pub fn scenario(&self) -> Scenario {
        self.scenario
    }

    fn parse(name: &str, args: Vec<String>) -> Dump {
        let fail = |code: i32, msg: String| -> ! {
            eprintln!("{name}: {msg}");
            std::process::exit(code)
        };
        let (Some([model, scenario, seed, trials]), config) = (args.get(..4), args.get(4)) else {
            fail(2, "usage: MODEL SCENARIO FIRST_SEED TRIALS [CONFIG]".into())
        };
        let parsed = (scenario.parse::<Scenario>(), seed.parse::<u64>(), trials.parse::<u64>());
        let (Ok(scenario), Ok(seed), Ok(trials)) = parsed else {
            fail(2, format!("bad scenario {scenario:?}, seed {seed:?} or trial count {trials:?}"))
        };
        let config = match config.map(|p| Config::load(std::path::Path::new(p))) {
            None => Config::default(),
            Some(Ok(c)) => c,
            Some(Err(e)) => fail(2, e.to_string()),
        };
        // MODEL is a weights file, or `oracle` / `em`.
        let kind: ProviderKind = model.parse().unwrap_or_else(|e| fail(2, format!("{e}")));
        let provider = Provider::new(kind, &config).unwrap_or_else(|e| fail(1, e));
        let out = std::io::BufWriter::new(std::io::stdout().lock());
        Dump { config, provider, scenario, seeds: seed..seed + trials, out }
    }

    /// A first line (a CSV header; set_dump's rows name their own type).
    #[allow(dead_code)]
    pub fn header(&mut self, line: &str) {
        if writeln!(self.out, "{line}").is_err() {
            std::process::exit(0);
        }
    }

    /// Runs every trial with the model driving; `on_step` gets the trial seed, the simulator,
    /// the step and a line writer.
    pub fn run(
        mut self,
        mut on_step: impl FnMut(u64, &Simulator, StepView<'_>, &mut dyn FnMut(std::fmt::Arguments<'_>)),
    ) {
        let out = &mut self.out;
        let mut emit = |line: std::fmt::Arguments<'_>| {
            if writeln!(out, "{line}").is_err() {
                std::process::exit(0);
            }
        };
        for t in self.seeds.clone() {
            let Ok(compute) = Compute::new(ComputePolicy::Cpu) else { return };
            let scene = Scene::generate(self.scenario, t);
            run_trial_with(
                scene,
                &self.config,
                &mut self.provider,
                compute,
                t,
                |_, u| u,
                |sim, s| on_step(t, sim, s, &mut emit),
            );
        }
    }
}
