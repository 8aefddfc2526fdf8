"""Teacher-forced diagnostics: hand-made logits with known answers, and a bad run folder."""

import numpy as np

import jaxnav.diagnose as diagnose_cmd
from jaxnav.evaluation import failures


def test_diagnostics_on_hand_made_logits():
    obs = np.zeros((4, 11), np.float32)
    obs[:, :8] = 1.0
    obs[1, 3] = 0.0  # move 3 is illegal at step 1
    obs[:, 9] = [1.0, 2.0, 20.0, 60.0]  # distances
    obs[:, 10] = [0, 0, 5, 5]  # previous moves
    action = np.array([0, 2, 5, 1], np.int32)
    pred = np.array([0, 3, 5, 5])
    logits = np.eye(8, dtype=np.float32)[pred]
    d = failures.diagnose_logits(logits, obs, action, np.array([True, False, False, False]))
    assert d["accuracy"] == 0.5 and d["illegal_argmax"] == 0.25
    by = {b["from"]: b for b in d["by_distance"]}
    assert by[0.0]["steps"] == 1 and by[0.0]["accuracy"] == 1.0
    assert by[1.5]["accuracy"] == 0.0 and by[10.0]["accuracy"] == 1.0 and by[50.0]["accuracy"] == 0.0
    assert by[3.0]["accuracy"] is None
    assert d["prediction_repeats_previous"] == 2 / 3 and d["label_repeats_previous"] == 1 / 3


def test_bad_run_folder_is_one_line(tmp_path, capsys):
    assert diagnose_cmd.main(["--run", str(tmp_path / "absent")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "absent" in err and "\n" not in err
