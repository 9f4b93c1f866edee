# crowdspec on GitHub Actions: the scenario checks split over a matrix of shards, each shard's
# result folder uploaded as an artefact, and one job that merges them, publishes the JUnit
# report and the Markdown summary, and carries the check's exit code (0 pass, 1 fail,
# 3 inconclusive, 4 error). Copy to .github/workflows/ and set SHARDS and the matrix together.
name: scenario checks
on: [push, pull_request]
env:
  SHARDS: 4
jobs:
  shard:
    strategy:
      fail-fast: false
      matrix:
        shard: [1, 2, 3, 4]
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - run: cargo build --release --locked
      # a shard's exit code is 0 once its runs are written: verdicts need every shard
      - run: ./target/release/crowdspec check scenarios/ --shard ${{ matrix.shard }}/${{ env.SHARDS }} --out shard-${{ matrix.shard }}
      - uses: actions/upload-artifact@v4
        with:
          name: shard-${{ matrix.shard }}
          path: shard-${{ matrix.shard }}
  verdict:
    needs: shard
    if: always()
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - run: cargo build --release --locked
      # one folder per shard artefact, named after it
      - uses: actions/download-artifact@v4
      - run: ./target/release/crowdspec merge shard-* --format junit > check.xml || true
      - run: ./target/release/crowdspec merge shard-* --format markdown >> "$GITHUB_STEP_SUMMARY" || true
      - uses: actions/upload-artifact@v4
        with:
          name: junit
          path: check.xml
      # the table, and the exit code of the whole check
      - run: ./target/release/crowdspec merge shard-*
