"""The large-frame Fast DDS profile: found, taken up by bag_player by default, never over a user's own."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from radarsfd_core.errors import ConfigError
from radarsfd_ros.bag_player import build_parser
from radarsfd_ros.fastdds import PROFILE_ENV_VARS, large_frames_profile, use_profile

NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


def test_shipped_profile_is_found_and_gives_a_16_mb_shared_memory_segment():
    path = large_frames_profile()
    assert path is not None and path.name == "fastdds_large_frames.xml"
    root = ET.parse(path).getroot()
    segment = root.find(f"{NS}transport_descriptors/{NS}transport_descriptor/{NS}segment_size")
    assert int(segment.text) >= 16 * 1024 * 1024  # one 1.57 MB frame and its history fit
    participant = root.find(f"{NS}participant")
    assert participant.get("is_default_profile") == "true"  # applies without naming it in code


def test_bag_player_uses_the_profile_by_default():
    args = build_parser().parse_args(["/some/bag"])
    assert args.fastdds_profile == str(large_frames_profile())


def test_use_profile_sets_both_variables_and_respects_an_exported_one(tmp_path):
    env: dict[str, str] = {}
    assert use_profile(large_frames_profile(), env) == str(large_frames_profile())
    assert all(env[v] == str(large_frames_profile()) for v in PROFILE_ENV_VARS)
    own = tmp_path / "mine.xml"
    own.write_text("<profiles/>")
    env = {"FASTRTPS_DEFAULT_PROFILES_FILE": str(own)}
    assert use_profile(large_frames_profile(), env) == str(own) and env == {"FASTRTPS_DEFAULT_PROFILES_FILE": str(own)}
    env = {}
    assert use_profile("", env) is None and env == {}
    with pytest.raises(ConfigError, match="no such file"):
        use_profile(tmp_path / "missing.xml", {})
