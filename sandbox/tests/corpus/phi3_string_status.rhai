// Reward with a status message for debugging.
fn reward(obs) {
    let status = "driving";
    if obs.collision {
        status = "crashed";
    }
    let r = obs.ego_speed * 0.05;
    if status == "crashed" {
        r = -10.0;
    }
    print("status: " + status);
    #{ reward: r }
}
