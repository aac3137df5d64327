// Encourage safe overtaking of slower vehicles.
const SAFE_GAP = 30.0;

fn reward(obs) {
    let rewards = #{};

    // Progress along the route, normalised per step
    rewards.progress = obs.progress_step / 2.0;

    // Penalise tailgating
    let headway = obs.front_gap / (obs.ego_speed + 0.1);
    if headway < 1.5 {
        rewards.headway = -(1.5 - headway);
    } else {
        rewards.headway = 0.0;
    }

    // Reward a lane change only when the target lane is free
    rewards.lane_change = 0.0;
    if obs.lane_change {
        if obs.left_lane_free || obs.right_lane_free {
            rewards.lane_change = 0.2;
        } else {
            rewards.lane_change = -0.5;
        }
    }

    rewards.safety = if obs.collision { -50.0 } else { 0.0 };
    rewards
}
