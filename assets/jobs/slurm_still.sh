#!/bin/bash
# A large still as a Slurm job array: array task I of N renders band I of the rows
# (`raypack render --tile I/N`, with its metadata in BAND.exr.json), then one job that waits
# for the whole array merges the bands.
#
#   sbatch assets/jobs/slurm_still.sh SCENE BANDS_DIR
#   sbatch --dependency=afterok:<array job id> --wrap \
#       "raypack merge BANDS_DIR/band_*.exr -o still.exr"
#
# Keep BANDS equal to the array's size (--array=0-<BANDS-1>) and the options equal in every
# task: `raypack merge` refuses bands of another size, scene or option set.
#SBATCH --job-name=raypack-still
#SBATCH --array=0-3
#SBATCH --gres=gpu:1
#SBATCH --cpus-per-task=8
#SBATCH --mem=32G
#SBATCH --time=01:00:00
#SBATCH --output=raypack-still-%A_%a.log
set -euo pipefail

BANDS=4
SCENE=${1:?usage: sbatch slurm_still.sh SCENE BANDS_DIR}
BANDS_DIR=${2:?usage: sbatch slurm_still.sh SCENE BANDS_DIR}
mkdir -p "$BANDS_DIR"

raypack render "$SCENE" --size 16384x16384 --shading ao --ao-samples 16 --backend gpu \
    --tile "${SLURM_ARRAY_TASK_ID}/${BANDS}" -o "$BANDS_DIR/band_${SLURM_ARRAY_TASK_ID}.exr"
