# The regression gate and the leaderboard page. On a pull request: run the gate suite (tasks/ci)
# with the main branch's code and with the pull request's, compare them (scripts/ci-gate: the
# comparison lands in the job's summary) and fail on a regression; on a push to main: publish the
# leaderboard page (GitHub Pages, SITE/index.html). pip's downloads are cached, keyed on the
# constraints files both checkouts install under.
name: leaderboard
on:
  pull_request:
  push:
    branches: [main]
permissions:
  contents: read
jobs:
  gate:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4
        with:
          path: new
      - uses: actions/checkout@v4
        with:
          ref: main
          path: base
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
          cache-dependency-path: |
            new/constraints.txt
            base/constraints.txt
      - name: The main branch's results of the gate suite
        run: base/poleharness bench base/tasks/ci --out base-out
      - name: Gate (bench, leaderboard, compare --ignore-params --fail-worse 10)
        run: new/scripts/ci-gate new/tasks/ci base-out new-out site 10
      - name: Keep the results and the page
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: gate-results
          path: |
            new-out
            site
      - name: Page artefact
        if: github.event_name == 'push'
        uses: actions/upload-pages-artifact@v3
        with:
          path: site
  publish:
    if: github.event_name == 'push'
    needs: gate
    runs-on: ubuntu-latest
    permissions:
      pages: write
      id-token: write
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - id: deployment
        uses: actions/deploy-pages@v4
