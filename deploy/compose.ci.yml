# CI's layer over docker-compose.yml (.ci/stack): no registry is reachable there, so the
# images are the ones .ci/stack just built on the local Debian base, the zenoh router is the
# zenoh-python stand-in from the edge image with the same router.json5, and the edge runs
# the models in $HRC_MODELS_DIR (exported by `hrc export --variant tiny` until trained
# defaults are baked into the image from models/).
services:
  zenoh:
    image: ${HRC_EDGE_IMAGE:?set HRC_EDGE_IMAGE}
    command: ["python", "/opt/hrc/zenohd_standin.py", "-c", "/etc/zenoh/router.json5"]

  cloud:
    image: ${HRC_CLOUD_IMAGE:?set HRC_CLOUD_IMAGE}

  edge:
    image: ${HRC_EDGE_IMAGE:?set HRC_EDGE_IMAGE}
    environment:
      # The tiny variant's input lengths (its manifest; the edge refuses models that differ),
      # and a tick every 15 frames (2 per second at the replay's 30 fps).
      HRC_FRAMES: "4"
      HRC_SKELETON_FRAMES: "12"
      HRC_STRIDE: "15"
      # Those tiny models are exported untrained (manifest training: null), which the edge
      # refuses unless told; only this CI overlay says so, never docker-compose.yml.
      HRC_ALLOW_UNTRAINED: "1"
    volumes:
      - ${HRC_MODELS_DIR:?set HRC_MODELS_DIR}:/models:ro

  replay:
    image: ${HRC_EDGE_IMAGE:?set HRC_EDGE_IMAGE}
