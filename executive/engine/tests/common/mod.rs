//! Helpers: trees from YAML text with scripted mocks for single-letter leaf kinds.
#![allow(dead_code)]

use std::path::Path;

use catena_engine::{
    LoadOptions, Mission, MockHandle, MockSpec, Mocks, NodeInfo, Registry, Status, Tree,
};

#[allow(unused_imports)]
pub use catena_engine::Status::{Failure as F, Running as R, Skipped as K, Success as S};

pub struct Fixture {
    pub tree: Tree,
    pub handles: Vec<(String, MockHandle)>,
}

impl Fixture {
    /// `mocks`: (kind or name, statuses).
    pub fn new(yaml: &str, mocks: &[(&str, MockSpec)]) -> Fixture {
        Self::with_registry(yaml, mocks, &Registry::new())
    }

    pub fn with_registry(yaml: &str, mocks: &[(&str, MockSpec)], reg: &Registry) -> Fixture {
        let mut m = Mocks::new();
        let handles = mocks
            .iter()
            .map(|(k, spec)| (k.to_string(), m.by_name_or_kind(k, spec.clone())))
            .collect();
        let opts = LoadOptions {
            mocks: m,
            ..Default::default()
        };
        let mission = Mission::from_source(Path::new("test.yaml"), yaml, reg, &opts)
            .unwrap_or_else(|e| panic!("load failed:\n{e}"));
        let tree = mission
            .build(reg, &opts)
            .unwrap_or_else(|e| panic!("build failed:\n{e}"));
        Fixture { tree, handles }
    }

    pub fn mock(&self, k: &str) -> &MockHandle {
        &self
            .handles
            .iter()
            .find(|(n, _)| n == k)
            .unwrap_or_else(|| panic!("no mock {k}"))
            .1
    }

    /// Ticks of the mock `k` (all its instances).
    pub fn ticks(&self, k: &str) -> usize {
        self.mock(k).ticks()
    }
    pub fn halts(&self, k: &str) -> u32 {
        self.mock(k).halts()
    }

    /// Ticks `n` times at 0.1 s intervals continuing from the tree's tick count.
    pub fn run(&mut self, n: usize) -> Vec<Status> {
        (0..n)
            .map(|_| {
                let t = self.tree.tick_count() as f64 * 0.1;
                self.tree.tick(t).status
            })
            .collect()
    }

    pub fn tick(&mut self) -> Status {
        self.run(1)[0]
    }

    pub fn node(&self, path: &str) -> NodeInfo {
        self.tree
            .nodes()
            .into_iter()
            .find(|n| &*n.path == path)
            .unwrap_or_else(|| {
                let all: Vec<String> = self
                    .tree
                    .nodes()
                    .iter()
                    .map(|n| n.path.to_string())
                    .collect();
                panic!("no node {path}; nodes: {all:?}")
            })
    }
}

pub fn m(statuses: &[Status]) -> MockSpec {
    MockSpec::new(statuses.iter().copied())
}
