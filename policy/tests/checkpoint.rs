//! Checkpoint round trips, validation errors and exact copies, for every learner.

use ogr_policy::{ActMode, CartPole, Ppo, PpoConfig, VecEnv};

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn observations(n: usize) -> Vec<f32> {
    (0..n * 4)
        .map(|i| ((i * 37 % 101) as f32 / 101.0 - 0.5) * 0.2)
        .collect()
}

fn trained_ppo() -> Ppo {
    let mut config = PpoConfig::cleanrl();
    config.num_steps = 16;
    let mut ppo = Ppo::new(config, 4, &[2], 9).unwrap();
    let mut envs = VecEnv::new(vec![CartPole::new(), CartPole::new()], 9).unwrap();
    ppo.train(&mut envs, 64, &mut ogr_policy::agent::keep_going)
        .unwrap();
    ppo
}

#[test]
fn ppo_round_trip_picks_the_same_actions_and_continues_identically() {
    let mut ppo = trained_ppo();
    let dir = tempfile::tempdir().unwrap();
    ppo.save(dir.path()).unwrap();
    let mut loaded = Ppo::load(dir.path()).unwrap();
    assert_eq!(loaded.config(), ppo.config());
    assert_eq!(loaded.env_steps(), ppo.env_steps());
    assert_eq!(loaded.updates(), ppo.updates());
    let obs = observations(64);
    assert_eq!(
        loaded.act(&obs, ActMode::Greedy).unwrap(),
        ppo.act(&obs, ActMode::Greedy).unwrap()
    );
    // Same RNG position: sampled actions agree too.
    assert_eq!(
        loaded.act(&obs, ActMode::Sample).unwrap(),
        ppo.act(&obs, ActMode::Sample).unwrap()
    );
    assert_eq!(loaded.values(&obs).unwrap(), ppo.values(&obs).unwrap());
    // Optimiser state came back: one more training call gives identical weights.
    let mut e1 = VecEnv::new(vec![CartPole::new(), CartPole::new()], 5).unwrap();
    let mut e2 = VecEnv::new(vec![CartPole::new(), CartPole::new()], 5).unwrap();
    ppo.train(&mut e1, 32, &mut ogr_policy::agent::keep_going)
        .unwrap();
    loaded
        .train(&mut e2, 32, &mut ogr_policy::agent::keep_going)
        .unwrap();
    assert_eq!(
        loaded.actor().params().to_host().unwrap(),
        ppo.actor().params().to_host().unwrap()
    );
}

#[test]
fn ppo_normalisation_state_round_trips_exactly() {
    let config = PpoConfig {
        num_steps: 16,
        norm_obs: true,
        norm_reward: true,
        ..PpoConfig::cleanrl()
    };
    let mut ppo = Ppo::new(config, 4, &[2], 9).unwrap();
    let mut envs = VecEnv::new(vec![CartPole::new(), CartPole::new()], 9).unwrap();
    ppo.train(&mut envs, 96, &mut ogr_policy::agent::keep_going)
        .unwrap();
    let state = ppo.normalizer().clone();
    let obs_rms = state.obs.as_ref().expect("observation moments");
    assert!(obs_rms.count > 90.0, "moments track the observations seen");
    assert!(state.ret.is_some() && state.returns.len() == 2);
    let dir = tempfile::tempdir().unwrap();
    ppo.save(dir.path()).unwrap();
    let mut loaded = Ppo::load(dir.path()).unwrap();
    assert_eq!(loaded.normalizer(), &state, "every moment bit-exact");
    let obs = observations(64);
    assert_eq!(
        loaded.act(&obs, ActMode::Greedy).unwrap(),
        ppo.act(&obs, ActMode::Greedy).unwrap()
    );
    assert_eq!(loaded.values(&obs).unwrap(), ppo.values(&obs).unwrap());
    // Both continue identically (the moments keep moving the same way).
    let mut e1 = VecEnv::new(vec![CartPole::new(), CartPole::new()], 5).unwrap();
    let mut e2 = VecEnv::new(vec![CartPole::new(), CartPole::new()], 5).unwrap();
    ppo.train(&mut e1, 32, &mut ogr_policy::agent::keep_going)
        .unwrap();
    loaded
        .train(&mut e2, 32, &mut ogr_policy::agent::keep_going)
        .unwrap();
    assert_eq!(loaded.normalizer(), ppo.normalizer());
    assert_eq!(
        loaded.actor().params().to_host().unwrap(),
        ppo.actor().params().to_host().unwrap()
    );
    // A meta.json without the state it needs is refused with its path named.
    let meta_path = dir.path().join("meta.json");
    let text = std::fs::read_to_string(&meta_path).unwrap();
    let mut meta: serde_json::Value = serde_json::from_str(&text).unwrap();
    meta.as_object_mut().unwrap().remove("normalizer");
    std::fs::write(&meta_path, meta.to_string()).unwrap();
    let e = Ppo::load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("normalisation state"), "{e}");
}

#[test]
fn ppo_clone_is_exact_and_independent() {
    let mut ppo = trained_ppo();
    let mut copy = ppo.try_clone().unwrap();
    let obs = observations(32);
    assert_eq!(copy.values(&obs).unwrap(), ppo.values(&obs).unwrap());
    assert_eq!(
        copy.act(&obs, ActMode::Sample).unwrap(),
        ppo.act(&obs, ActMode::Sample).unwrap()
    );
    let before = ppo.actor().params().to_host().unwrap();
    let mut envs = VecEnv::new(vec![CartPole::new(), CartPole::new()], 3).unwrap();
    copy.train(&mut envs, 64, &mut ogr_policy::agent::keep_going)
        .unwrap();
    assert_ne!(copy.actor().params().to_host().unwrap(), before);
    assert_eq!(ppo.actor().params().to_host().unwrap(), before);
}

#[test]
fn loading_validates_files_algorithm_and_shapes() {
    let ppo = trained_ppo();
    let dir = tempfile::tempdir().unwrap();
    // Missing directory: the error names the file.
    let missing = dir.path().join("nope");
    let err = Ppo::load(&missing).unwrap_err().to_string();
    assert!(err.contains("meta.json"), "{err}");

    ppo.save(dir.path()).unwrap();
    let meta_path = dir.path().join("meta.json");
    let meta = std::fs::read_to_string(&meta_path).unwrap();

    // Wrong algorithm.
    std::fs::write(&meta_path, meta.replace("\"ppo\"", "\"dqn\"")).unwrap();
    let err = Ppo::load(dir.path()).unwrap_err().to_string();
    assert!(err.contains("written by dqn"), "{err}");

    // Shapes that do not match the weights file.
    let mut value: serde_json::Value = serde_json::from_str(&meta).unwrap();
    value["observation_len"] = 6.into();
    std::fs::write(&meta_path, value.to_string()).unwrap();
    let err = Ppo::load(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("shape"),
        "{err}"
    );

    // An absurd size in the metadata is caught against the file before any allocation.
    let mut value: serde_json::Value = serde_json::from_str(&meta).unwrap();
    value["observation_len"] = 1_000_000_000_000u64.into();
    value["config"]["actor_hidden"] = serde_json::json!([1_000_000_000, 64]);
    std::fs::write(&meta_path, value.to_string()).unwrap();
    let err = Ppo::load(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("actor.0.weight"),
        "{err}"
    );

    // Malformed metadata.
    std::fs::write(&meta_path, "{ not json").unwrap();
    let err = Ppo::load(dir.path()).unwrap_err().to_string();
    assert!(err.contains("malformed metadata"), "{err}");

    // Corrupt weights.
    std::fs::write(&meta_path, &meta).unwrap();
    std::fs::write(dir.path().join("model.safetensors"), b"garbage").unwrap();
    let err = Ppo::load(dir.path()).unwrap_err().to_string();
    assert!(err.contains("model.safetensors"), "{err}");
}

#[test]
fn paper_preset_builds_the_driving_shapes() {
    let config = PpoConfig::paper();
    assert_eq!(config.actor_hidden, vec![256, 128]);
    assert_eq!(config.update_epochs, 50);
    // Driving observation: 4 * (1 + 5 vehicles); actions: 5 waypoints x 5 speeds x 3 lanes.
    let mut ppo = Ppo::new(config, 24, &[5, 5, 3], 0).unwrap();
    let actions = ppo.act(&vec![0.1; 24 * 3], ActMode::Sample).unwrap();
    assert_eq!(actions.len(), 9);
    assert!(actions.chunks(3).all(|a| a[0] < 5 && a[1] < 5 && a[2] < 3));
    assert!(ppo.act(&[0.0; 5], ActMode::Greedy).is_err());
    // Environments of another shape are refused, not trained on.
    let mut cartpoles = VecEnv::new(vec![CartPole::new()], 0).unwrap();
    let err = ppo
        .train(&mut cartpoles, 10, &mut ogr_policy::agent::keep_going)
        .unwrap_err();
    assert!(err.to_string().contains("observation length"), "{err}");
}

fn cartpoles(n: usize, seed: u64) -> VecEnv<CartPole> {
    VecEnv::new((0..n).map(|_| CartPole::new()).collect(), seed).unwrap()
}

#[test]
fn dqn_round_trip_and_clone() {
    let mut config = ogr_policy::DqnConfig::cartpole();
    config.off_policy.learning_starts = 100;
    config.off_policy.batch_size = 16;
    config.off_policy.train_frequency = 1;
    let mut dqn = ogr_policy::Dqn::new(config, 4, &[2], 4).unwrap();
    dqn.train(
        &mut cartpoles(2, 4),
        400,
        &mut ogr_policy::agent::keep_going,
    )
    .unwrap();
    assert!(dqn.updates() > 0);
    let dir = tempfile::tempdir().unwrap();
    dqn.save(dir.path()).unwrap();
    let mut loaded = ogr_policy::Dqn::load(dir.path()).unwrap();
    let obs = observations(50);
    assert_eq!(loaded.q_values(&obs).unwrap(), dqn.q_values(&obs).unwrap());
    assert_eq!(
        loaded.act(&obs, ActMode::Sample).unwrap(),
        dqn.act(&obs, ActMode::Sample).unwrap()
    );
    assert!(Ppo::load(dir.path())
        .unwrap_err()
        .to_string()
        .contains("written by dqn"));

    let mut copy = dqn.try_clone().unwrap();
    assert_eq!(
        copy.act(&obs, ActMode::Sample).unwrap(),
        dqn.act(&obs, ActMode::Sample).unwrap()
    );
    let before = dqn.q_values(&obs).unwrap();
    copy.train(
        &mut cartpoles(2, 8),
        200,
        &mut ogr_policy::agent::keep_going,
    )
    .unwrap();
    assert_ne!(copy.q_values(&obs).unwrap(), before);
    assert_eq!(dqn.q_values(&obs).unwrap(), before);
}

#[test]
fn sac_round_trip_and_clone() {
    let mut config = ogr_policy::SacConfig::cartpole();
    config.off_policy.learning_starts = 100;
    config.off_policy.batch_size = 16;
    let mut sac = ogr_policy::Sac::new(config, 4, &[2], 6).unwrap();
    sac.train(
        &mut cartpoles(2, 6),
        300,
        &mut ogr_policy::agent::keep_going,
    )
    .unwrap();
    assert!(sac.updates() > 0);
    let dir = tempfile::tempdir().unwrap();
    sac.save(dir.path()).unwrap();
    let mut loaded = ogr_policy::Sac::load(dir.path()).unwrap();
    let obs = observations(50);
    assert_eq!(loaded.alpha().unwrap(), sac.alpha().unwrap());
    assert_eq!(
        loaded.act(&obs, ActMode::Greedy).unwrap(),
        sac.act(&obs, ActMode::Greedy).unwrap()
    );
    assert_eq!(
        loaded.act(&obs, ActMode::Sample).unwrap(),
        sac.act(&obs, ActMode::Sample).unwrap()
    );

    let mut copy = sac.try_clone().unwrap();
    assert_eq!(
        copy.act(&obs, ActMode::Sample).unwrap(),
        sac.act(&obs, ActMode::Sample).unwrap()
    );
    let before = sac.actor().params().to_host().unwrap();
    copy.train(
        &mut cartpoles(2, 8),
        200,
        &mut ogr_policy::agent::keep_going,
    )
    .unwrap();
    assert_ne!(copy.actor().params().to_host().unwrap(), before);
    assert_eq!(sac.actor().params().to_host().unwrap(), before);
}

#[test]
fn same_seed_same_run_whatever_the_worker_threads() {
    let run = |workers: usize| {
        let mut config = PpoConfig::cleanrl();
        config.num_steps = 32;
        let mut ppo = Ppo::new(config, 4, &[2], 11).unwrap();
        let mut envs = VecEnv::new((0..4).map(|_| CartPole::new()).collect(), 11)
            .unwrap()
            .with_workers(workers);
        let summary = ppo
            .train(&mut envs, 512, &mut ogr_policy::agent::keep_going)
            .unwrap();
        (ppo.actor().params().to_host().unwrap(), summary)
    };
    let (w1, s1) = run(1);
    let (w2, s2) = run(2);
    assert_eq!(w1, w2);
    assert_eq!(s1, s2);
    let (w3, _) = run(1);
    assert_eq!(w1, w3);
}

#[test]
fn learners_and_environments_can_move_between_threads() {
    fn assert_send<T: Send>() {}
    assert_send::<Ppo>();
    assert_send::<ogr_policy::Dqn>();
    assert_send::<ogr_policy::Sac>();
    assert_send::<VecEnv<CartPole>>();
    assert_send::<VecEnv<Box<dyn ogr_policy::Env>>>();
}

#[test]
fn any_checkpoint_loads_as_a_learner_of_its_algorithm() {
    let dir = tempfile::tempdir().unwrap();
    let obs = vec![0.05f32; 24 * 2];
    for algorithm in [
        ogr_policy::Algorithm::Ppo,
        ogr_policy::Algorithm::Dqn,
        ogr_policy::Algorithm::Sac,
    ] {
        let path = dir.path().join(algorithm.to_string());
        let mut learner = ogr_policy::Learner::with_defaults(algorithm, 24, &[5, 5, 3], 2).unwrap();
        learner.save(&path).unwrap();
        let mut loaded = ogr_policy::Learner::load(&path).unwrap();
        assert_eq!(loaded.algorithm(), algorithm);
        assert_eq!(
            loaded.act(&obs, ActMode::Greedy).unwrap(),
            learner.act(&obs, ActMode::Greedy).unwrap()
        );
        let mut copy = learner.try_clone().unwrap();
        assert_eq!(
            copy.act(&obs, ActMode::Sample).unwrap(),
            learner.act(&obs, ActMode::Sample).unwrap()
        );
    }
}
