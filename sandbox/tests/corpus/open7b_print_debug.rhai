fn reward(obs) {
    let speed_reward = obs.ego_speed / obs.speed_limit;
    let lane_reward = -abs(obs.lane_offset);
    print("speed reward: " + speed_reward);
    let collision_reward = if obs.collision { -10.0 } else { 0.0 };
    #{ speed: speed_reward, lane: lane_reward, collision: collision_reward }
}
