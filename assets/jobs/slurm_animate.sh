#!/bin/bash
# An animation as a Slurm job array: array task I of N renders part I of the frames (`raypack
# animate --shard I/N`), all into one shared folder, 0000.png, 0001.png, ...
#
#   sbatch assets/jobs/slurm_animate.sh SCENE.glb FRAMES_DIR
#
# Keep SHARDS equal to the array's size (--array=0-<SHARDS-1>), and the options equal in
# every task: a frame's image depends only on the scene, its index and the options. A task
# that failed can be run again alone (sbatch --array=I assets/jobs/slurm_animate.sh ...):
# --resume skips the frames it had already written.
#SBATCH --job-name=raypack-animate
#SBATCH --array=0-7
#SBATCH --gres=gpu:1
#SBATCH --cpus-per-task=8
#SBATCH --mem=16G
#SBATCH --time=02:00:00
#SBATCH --output=raypack-animate-%A_%a.log
set -euo pipefail

SHARDS=8
SCENE=${1:?usage: sbatch slurm_animate.sh SCENE.glb FRAMES_DIR}
FRAMES_DIR=${2:?usage: sbatch slurm_animate.sh SCENE.glb FRAMES_DIR}

raypack animate "$SCENE" -o "$FRAMES_DIR" \
    --fps 30 --size 1920x1080 --update auto --rebuild-every 60 --backend gpu \
    --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" --resume
