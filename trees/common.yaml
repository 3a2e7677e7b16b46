# Subtrees shared by the missions (include: [common.yaml]). A file with only subtrees is a
# library: `catena validate` checks it, `catena run` needs a main tree.
description: Reusable subtrees for every mission.
subtrees:
  SetPhase:
    description: Publish the mission phase (the executive reports the key `phase`).
    ports: { to: { type: string, doc: "the new phase" } }
    main: { SetBlackboard: { key: phase, value: "{to}" } }
  WaitUntil:
    description: Running until the bool `flag` is true (checked once per tick), failing after timeout_s.
    ports:
      flag: { type: bool, doc: "pass a key: flag: \"{chain_seen}\"" }
      timeout_s: { type: f64, default: 60.0 }
    main:
      Timeout:
        timeout_s: "{timeout_s}"
        child:
          RetryUntilSuccessful:
            num_attempts: -1
            child:
              Precondition: { if: "{flag}", child: AlwaysSuccess }
