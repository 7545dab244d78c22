"""The second, independent test hand: a trimesh mesh hand (palm, thumb and finger segments with population bone
lengths, 5th / 50th / 95th percentile sizes) rendered by ray casting over textured backgrounds, with a held object,
several skin tones and lights and a still, panning or shaking camera. It writes the same truth as the stub planner
and is designed apart from it, so that the extractor, tuned on the stub, can be measured on a hand it never saw.

Entry point: tests.mesh_hand.stages.make_mesh_stages.
"""
