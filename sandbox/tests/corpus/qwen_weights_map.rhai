// Weighted sum of normalised terms; weights kept in one map for easy tuning.
fn reward(obs) {
    let w = #{
        speed: 0.4,
        comfort: 0.2,
        lane: 0.2,
        safety: 0.2
    };

    let speed_term = 1.0 - abs(obs.speed_ratio - 1.0);
    let comfort_term = -(abs(obs.ego_jerk) / 200.0) - abs(obs.steering_rate) / 10.0;
    let lane_term = -abs(obs.lane_offset) / 2.0;
    let safety_term = if obs.min_ttc < 2.0 { -(2.0 - obs.min_ttc) } else { 0 };

    print("speed=" + speed_term + " comfort=" + comfort_term + " ttc=" + obs.min_ttc);

    #{
        speed: w.speed * speed_term,
        comfort: w.comfort * comfort_term,
        lane: w.lane * lane_term,
        safety: w.safety * safety_term,
        crash: if obs.collision { -15.0 } else { 0.0 }
    }
}
