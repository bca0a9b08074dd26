"""The rig library names its settings (``RigOptions.budget``); ``rkctl connect`` and ``plant-server`` name their flags.

:func:`flag_message` turns a library message into the command line's words, so
``RigOptions.budget: expected a fraction ...`` reads ``--budget: expected a
fraction ...`` on the terminal.
"""

from __future__ import annotations

import re
from typing import Mapping

__all__ = ["CONNECT_FLAGS", "SERVER_FLAGS", "flag_message"]

#: Settings of ``rkctl connect`` -> its flags.
CONNECT_FLAGS: Mapping[str, str] = {
    "RigOptions.lockstep": "--lockstep", "RigOptions.speed": "--speed", "RigOptions.budget": "--budget",
    "RigOptions.io_timeout": "--io-timeout", "RigOptions.connect_timeout": "--connect-timeout", "RigOptions.give_up": "--give-up",
    "RigOptions.reset": "--reset", "Security.mode": "--security", "Security.certificate": "--certificate",
    "Security.private_key": "--private-key", "Security.server_certificate": "--server-certificate", "Security.user": "--user",
    "Security.password": "a password (--password-file or $RKCTL_OPCUA_PASSWORD)", "Security.token_file": "--token-file", "OpcUaPlant.mapping": "--mapping FILE",
    "run_connected.mapping_file": "--mapping", "OpcUaPlant.manifest": "--plant", "OpcUaPlant.endpoint": "ENDPOINT",
}

#: Settings of ``rkctl plant-server`` -> its flags.
SERVER_FLAGS: Mapping[str, str] = {
    "ServerConfig.endpoint": "--endpoint", "ServerConfig.lockstep": "--lockstep", "ServerConfig.speed": "--speed",
    "ServerConfig.security": "--security", "ServerConfig.certificate": "--certificate", "ServerConfig.private_key": "--private-key",
    "ServerConfig.users": "--users", "ServerConfig.duration": "--duration", "ServerConfig.watchdog": "--watchdog",
    "ServerConfig.insecure": "--insecure", "ServerConfig.token_file": "--token-file",
}


def flag_message(message: str, flags: Mapping[str, str]) -> str:
    """``message`` with every setting name of ``flags`` replaced by its flag (whole names only).

    Parameters
    ----------
    message : str
        A one-line library message.
    flags : mapping
        Setting name -> flag (:data:`CONNECT_FLAGS`, :data:`SERVER_FLAGS`).
    """
    names = sorted(flags, key=len, reverse=True)
    pattern = re.compile(r"(?<![\w.])(" + "|".join(re.escape(n) for n in names) + r")(?![\w])")
    return pattern.sub(lambda m: flags[m.group(1)], message)
