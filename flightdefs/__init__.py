"""What the ground station (`gcs`) and the emulator (`sitl_plant`) must agree on, in one home
below both (and below `trajectories`, which may use the rotations).

- `rotations`: quaternion/rotation-matrix/Euler maths (scalar-first, named `q_ned_frd`), numpy
  and plain-float variants;
- `frames`: the paper's north-west-up/FLU frame <-> the project's NED/FRD, in one place;
- `mavlink_ids`: the MAVLink numbers both sides use, and the emulator's vendor id;
- `mavlink_signing`: MAVLink 2 signing (keys, signer, verifier with the C library's rule);
- `mcap_schemas`: the topics, frames and JSON Schemas both MCAP logs write;
- `paths`: the bundled data folders and how a vehicle argument resolves.

Pure: numpy and the standard library only; imports nothing of ours.
"""
