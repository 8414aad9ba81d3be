"""`exprgen evaluate readability`: cross-dissolves, blind sheets whose key stays apart, and the scorer of a
person's names."""

import json

import numpy as np
import pytest

from exprgen_core.vocabulary import EXPRESSIONS
from exprgen_core.cli import main
from exprgen.data.expressions import ckplus_held_out
from exprgen_core.errors import UserError
from exprgen.transfer import readability
from exprgen.transfer.readability import (KEY_DIR, Sequence, add_naming, dissolve, face_pairs, load_sequences,
                                          namings_of, read_names, score_sheets, write_results)
from exprgen.transfer.runtime import TransferNetworks


def test_a_dissolve_runs_from_one_image_to_the_other_in_even_steps():
    start, end = np.zeros((4, 4), np.uint8), np.full((4, 4), 200, np.uint8)
    frames = dissolve(start, end, 10)
    assert frames.shape == (11, 4, 4) and frames.dtype == np.uint8
    assert np.array_equal(frames[0], start) and np.array_equal(frames[-1], end)
    assert np.array_equal(frames[:, 0, 0], np.arange(0, 201, 20))


def test_dissolves_go_from_neutral_to_each_peak_and_between_one_subjects_classes():
    face = np.zeros((2, 2), np.uint8)
    sequences = [Sequence("S010", "S010_002", "surprise", face, face), Sequence("S010", "S010_004", "anger", face, face),
                 Sequence("S011", "S011_001", "joy", face, face)]
    names = [name for name, _, _ in face_pairs(sequences)]
    assert names == ["S010_002 neutral->surprise", "S010_004 neutral->anger", "S011_001 neutral->joy",
                     "S010 anger->surprise"]


def test_the_sequences_are_held_out_ckplus_peaks_with_their_neutral_first_frames():
    sequences = load_sequences()
    assert len(sequences) > 50
    assert all(ckplus_held_out(s.name) for s in sequences)  # the HCNN trains on the other subjects
    assert {s.label for s in sequences} == set(EXPRESSIONS) - {"neutral"}
    s = sequences[0]
    assert s.neutral.shape == s.peak.shape == (48, 48) and not np.array_equal(s.neutral, s.peak)


def write_names(path, names):
    path.write_text("".join(f"{number} {name}\n" for number, name in names.items()))


def test_names_files_are_read_and_their_mistakes_named(tmp_path):
    path = tmp_path / "names.txt"
    write_names(path, {1: "joy", 2: "anger"})
    assert read_names(path, 2, EXPRESSIONS) == {1: "joy", 2: "anger"}
    path.write_text("1 joy\n2 happy\n")
    with pytest.raises(UserError, match=r"names.txt:2: 'happy' is not a class"):
        read_names(path, 2, EXPRESSIONS)
    path.write_text("1 joy\n3 anger\n")
    with pytest.raises(UserError, match=r"names.txt:2: write `NUMBER CLASS` with a number from 1 to 2"):
        read_names(path, 2, EXPRESSIONS)
    path.write_text("1 joy\n")
    with pytest.raises(UserError, match="no name for 2; name every render on the sheet"):
        read_names(path, 2, EXPRESSIONS)


def test_scores_count_agreement_with_the_hcnn_the_true_class_and_each_key_pose_level(tmp_path):
    key = {
        "faces-mira": [{"number": 1, "face": "a", "true": "joy", "hcnn": "joy"},
                       {"number": 2, "face": "b", "true": "fear", "hcnn": "surprise"},
                       {"number": 3, "face": "c", "true": "anger", "hcnn": "anger"}],
        "poses-mira": [{"number": 1, "pose": "joy-1", "true": "joy", "intensity": 0.35},
                       {"number": 2, "pose": "anger-3", "true": "anger", "intensity": 1.0}],
        "faces-bolt": [{"number": 1, "face": "a", "true": "joy", "hcnn": "joy"}],
    }
    (tmp_path / KEY_DIR).mkdir()
    (tmp_path / KEY_DIR / "key.json").write_text(json.dumps(key))
    write_names(tmp_path / "names-faces-mira.txt", {1: "joy", 2: "surprise", 3: "disgust"})
    write_names(tmp_path / "names-poses-mira.txt", {1: "neutral", 2: "anger"})
    (tmp_path / "names-faces-bolt.txt").write_text("1 \n")  # not named yet: left out
    scores = score_sheets(tmp_path, EXPRESSIONS)
    assert set(scores) == {"faces-mira", "poses-mira"}
    faces = scores["faces-mira"]
    assert (faces["agree_hcnn"], faces["agree_true"]) == (2, 1)
    assert faces["per_hcnn_class"]["anger"] == [0, 1] and faces["per_hcnn_class"]["surprise"] == [1, 1]
    assert scores["poses-mira"]["per_level"] == {"1": [0, 1], "3": [1, 1]}
    assert faces["names"] == ["joy", "surprise", "disgust"]
    readme = write_results(tmp_path, scores=scores, named_by="a tester")[1].read_text()
    assert "Named by: a tester." in readme and "| faces-mira | 3 | 2 (67%) | 1 |" in readme
    assert "| poses-mira | 2 | 1 | 0/1 | 0/0 | 1/1 |" in readme

    # A second person names the same sheets in the same files: both namings are kept, each with its names.
    write_names(tmp_path / "names-faces-mira.txt", {1: "joy", 2: "surprise", 3: "anger"})
    readme = write_results(tmp_path, scores=score_sheets(tmp_path, EXPRESSIONS), named_by="another")[1].read_text()
    assert "Named by: a tester." in readme and "| faces-mira | 3 | 2 (67%) | 1 |" in readme
    assert "Named by: another." in readme and "| faces-mira | 3 | 3 (100%) | 2 |" in readme
    namings = json.loads((tmp_path / "results.json").read_text())["scores"]
    assert [(n["named_by"], n["sheets"]["faces-mira"]["names"][2]) for n in namings] == [("a tester", "disgust"),
                                                                                         ("another", "anger")]
    # The same namer scored again replaces their own naming only.
    write_results(tmp_path, scores=score_sheets(tmp_path, EXPRESSIONS), named_by="a tester")
    namings = json.loads((tmp_path / "results.json").read_text())["scores"]
    assert [(n["named_by"], n["sheets"]["faces-mira"]["agree_hcnn"]) for n in namings] == [("another", 3),
                                                                                           ("a tester", 3)]
    # One who named the key poses only gets no table of faces.
    readme = write_results(tmp_path, scores={"poses-mira": scores["poses-mira"]}, named_by="poses only")[1].read_text()
    poses_only = readme.split("Named by: poses only.")[1]
    assert "agree with the HCNN" not in poses_only and "| poses-mira | 2 | 1 |" in poses_only


def test_a_single_naming_written_before_several_could_be_is_kept_beside_a_new_one():
    earlier = {"named_by": "a tester", "sheets": {"faces-mira": {"agree_hcnn": 1}}}
    assert add_naming(earlier, "another", {}) == [earlier, {"named_by": "another", "sheets": {}}]
    assert namings_of(None) == [] and namings_of([earlier]) == [earlier]


def test_scoring_before_any_sheet_is_written_or_named_says_what_to_do(tmp_path):
    with pytest.raises(UserError, match="run `exprgen evaluate readability` first"):
        score_sheets(tmp_path, EXPRESSIONS)
    (tmp_path / KEY_DIR).mkdir()
    (tmp_path / KEY_DIR / "key.json").write_text(json.dumps({"faces-mira": [{"number": 1}]}))
    with pytest.raises(UserError, match="no sheet in .* is named yet"):
        score_sheets(tmp_path, EXPRESSIONS)


def test_sheets_hide_their_key_and_a_person_naming_the_hcnns_classes_agrees_fully(tmp_path, monkeypatch):
    networks = TransferNetworks.load()
    sequences = load_sequences()
    written = readability.write_sheets(networks, sequences, tmp_path, per_class=1)
    names = {path.name for path in written}
    assert {"faces-mira.png", "poses-bolt.png", "names-faces-mira.txt"} <= names
    key = json.loads((tmp_path / KEY_DIR / "key.json").read_text())
    # Nothing beside the sheets gives the order away: the names files are blank, numbered lines.
    assert (tmp_path / "names-faces-mira.txt").read_text() == "".join(f"{n} \n" for n in range(1, 8))
    faces = key["faces-mira"]
    assert sorted(item["true"] for item in faces) == sorted(EXPRESSIONS)
    assert [item["number"] for item in faces] == list(range(1, 8))
    assert len(key["poses-finn"]) == 21
    write_names(tmp_path / "names-faces-mira.txt", {item["number"]: item["hcnn"] for item in faces})
    monkeypatch.chdir(tmp_path)
    assert main(["evaluate", "readability", "--score", "--out", str(tmp_path), "--named-by", "the test"]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    assert [naming["sheets"]["faces-mira"]["agree_hcnn"] for naming in results["scores"]] == [7]
    # A second run of the sheets keeps what a person wrote.
    readability.write_sheets(networks, sequences, tmp_path, per_class=1)
    assert (tmp_path / "names-faces-mira.txt").read_text() != "".join(f"{n} \n" for n in range(1, 8))


def test_faint_readings_count_every_expressive_key_pose_of_every_character():
    networks = TransferNetworks.load()
    faint = readability.measure_faint_readings(networks)
    assert faint["scale_to_pixels"] == 3.0
    assert set(faint["characters"]) == {entry["name"] for entry in networks.manifest["characters"]}
    for figures in faint["characters"].values():
        assert figures["poses"] == 18
        assert 0.0 <= figures["faint_read_as_neutral"] <= 1.0
        # The SCNN reads the visible key poses of the characters it knows as their class, mostly.
        assert figures["key_poses_read_as_their_class"] >= 0.5


@pytest.mark.parametrize("blend", ["dissolve", "morph"])
def test_continuity_is_nil_for_a_face_that_stays_and_measured_for_one_that_changes(blend):
    networks = TransferNetworks.load()
    sequence = next(s for s in load_sequences() if s.label == "joy")
    still = readability.measure_continuity(networks, [("still", sequence.peak, sequence.peak)], blend)
    assert set(still["characters"]) == set(networks.rig_outputs)
    assert all(m["max"] < 1e-5 and m["within_limit"] == 1 for m in still["characters"].values())  # float noise
    smiling = readability.measure_continuity(networks, [("smiling", sequence.neutral, sequence.peak)], blend)
    mira = smiling["characters"]["mira"]
    assert smiling["blend"] == blend and smiling["pairs"] == 1 and mira["worst"] == "smiling"
    assert mira["max"] > 0.05 and 0.1 <= mira["share"] <= 1  # the largest of ten steps is at least a tenth
    with pytest.raises(ValueError, match="blend is one of dissolve, morph"):
        readability.pair_frames([("still", sequence.peak, sequence.peak)], "wipe")
