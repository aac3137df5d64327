//! Generalised advantage estimation (Schulman et al. 2016).

/// Computes GAE(λ) advantages and the value targets (`advantage + value`).
///
/// All slices are time-major over `num_envs` environments: entry `t * num_envs + e` is
/// step `t` of environment `e`. `dones[i]` says the episode ended *at* transition `i`
/// (terminated or truncated), so nothing is bootstrapped across it; a truncated step's
/// reward should already include `γ · V(final observation)`. `last_values` are the values of
/// the observations after the last step.
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    last_values: &[f32],
    num_envs: usize,
    gamma: f32,
    lambda: f32,
) -> (Vec<f32>, Vec<f32>) {
    let n = rewards.len();
    let steps = n / num_envs.max(1);
    let mut advantages = vec![0.0; n];
    for (e, &last_value) in last_values.iter().enumerate().take(num_envs) {
        let mut running = 0.0;
        for t in (0..steps).rev() {
            let i = t * num_envs + e;
            let next_value = if t + 1 == steps {
                last_value
            } else {
                values[i + num_envs]
            };
            let not_done = if dones[i] { 0.0 } else { 1.0 };
            let delta = rewards[i] + gamma * next_value * not_done - values[i];
            running = delta + gamma * lambda * not_done * running;
            advantages[i] = running;
        }
    }
    let returns = advantages.iter().zip(values).map(|(a, v)| a + v).collect();
    (advantages, returns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_hand_worked_example() {
        // One environment, three steps, the episode ends at step 1, gamma 0.5, lambda 0.5.
        // rewards 1, 2, 3; values 0.5, 1, 2; value after the rollout 4.
        // delta2 = 3 + 0.5*4 - 2 = 3          A2 = 3
        // delta1 = 2 + 0 - 1 = 1 (done)       A1 = 1
        // delta0 = 1 + 0.5*1 - 0.5 = 1        A0 = 1 + 0.25*1 = 1.25
        let (adv, ret) = gae(
            &[1.0, 2.0, 3.0],
            &[0.5, 1.0, 2.0],
            &[false, true, false],
            &[4.0],
            1,
            0.5,
            0.5,
        );
        assert_eq!(adv, vec![1.25, 1.0, 3.0]);
        assert_eq!(ret, vec![1.75, 2.0, 5.0]);
    }

    #[test]
    fn environments_are_independent_and_lambda_one_is_monte_carlo() {
        // Two envs interleaved; env 1 is env 0 shifted by 10 in reward.
        let rewards = [1.0, 11.0, 1.0, 11.0];
        let values = [0.0; 4];
        let dones = [false, false, true, true];
        let (adv, _) = gae(&rewards, &values, &dones, &[100.0, 100.0], 2, 0.9, 1.0);
        assert!((adv[0] - 1.9).abs() < 1e-6);
        assert!((adv[1] - 20.9).abs() < 1e-6);
        assert_eq!(adv[2], 1.0);
        assert_eq!(adv[3], 11.0);
    }
}
