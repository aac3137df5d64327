fn reward(obs) {
    let r = 0;
    if obs.ego_speed > 10.0 {
        r = r + 1;
    }
    if obs.ego_speed > 25.0 {
        r = r + 0.5;
    }
    if obs.collision == true {
        r = r - 10;
    }
    print("reward is " + r);
    #{ total_reward: r }
}
