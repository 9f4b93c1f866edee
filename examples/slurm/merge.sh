#!/bin/bash
# The verdicts of a finished crowdspec-array.sh: the table (and the check's exit code), JSON
# and JUnit. A missing shard is an error naming it, not a smaller sample.
#SBATCH --job-name=crowdspec-merge
#SBATCH --time=00:05:00
set -uo pipefail
crowdspec merge results/shard-* --format json > verdicts.json
crowdspec merge results/shard-* --format junit > verdicts.xml
crowdspec merge results/shard-* | tee verdicts.txt
