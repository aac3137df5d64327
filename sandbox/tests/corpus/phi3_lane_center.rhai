// This reward function rewards the car for staying in the center of the lane.
fn reward(obs) {
    let lane_reward = 0.0;
    let offset = obs.lane_offset;
    if offset < 0.0 {
        offset = -offset;
    }
    if offset < 0.2 {
        lane_reward = 1.0;
    } else if offset < 0.5 {
        lane_reward = 0.5;
    } else if offset < 1.0 {
        lane_reward = 0.0;
    } else {
        lane_reward = -1;
    }
    let speed_reward = obs.ego_speed / 40.0;
    let crash_reward = 0;
    if obs.collision {
        crash_reward = -5;
    }
    #{ lane: lane_reward, speed: speed_reward, crash: crash_reward }
}
