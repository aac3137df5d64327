fn reward(obs) {
    let goal_reward = 0.0;
    let d = obs.distance_to_goal;
    let total = obs.route_length;
    if total > 0 {
        goal_reward = 1.0 - d / total;
    }
    let bonus = 0.0;
    if obs.success { bonus = 50.0; }
    let penalty = 0.0;
    if obs.collision { penalty = -50.0; }
    if obs.off_road { penalty = -25.0; }
    #{ goal_reward: goal_reward, bonus: bonus, penalty: penalty }
}
