//! Headless simulator bridge: scene spec, kinematic Fetch, ray-cast head camera, metrics
