# The study's earlier rounds, which a results page (python -m iscm_torchrl.report) puts beside its own.
# Each round: its name, what was different then (before), its results page (from the repository's root)
# and a paragraph about it ({rel}: the link to its page from the page being made).
# beside: the round a preset's page stands beside; a preset not listed stands beside `default`'s.
rounds:
  round1:
    name: round 1
    before: before the fidelity fixes
    page: docs/round1/results.md
    about: >-
      The first study (3 seeds, 10,000 fine-tuning frames, the agent of the paper's text and URLB rather
      than of its code), its numbers as they were; its runs are gone, its page and figures are in
      [docs/round1/]({rel}).
  round2:
    name: round 2
    before: before the arm went where the action says
    page: docs/results.md
    about: >-
      The second study (5 seeds, 20,000 fine-tuning frames, the paper code's agent; its arm's IK held still
      on reachable targets and its tool moved about ten times faster than the real arm's), its numbers as
      they are on its page [docs/results.md]({rel}); its runs' files are in `results/study/`.
  round3:
    name: round 3
    before: before the task was calibrated
    page: docs/round3/results.md
    about: >-
      The third study (5 seeds, 20,000 pre-training and fine-tuning frames, the control ICM-Random-PR,
      the arm that goes where the action says, 1,000 seed frames, the scene of rounds 2-3: 4.5 cm cubes
      that the tool's hover misses), its numbers as they are on its page [docs/round3/results.md]({rel});
      its runs' files are in `results/round3/`.
beside:
  round3: round2
  round4: round3
  default: round1
