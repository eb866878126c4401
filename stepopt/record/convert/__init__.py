"""Pure functions from stepopt's own types to recorded messages (plain dicts matching the topics' schemas).

One module per kind of data: ``plans`` (requests, replies, solve stats), ``footsteps``,
``obstacles``, ``balance`` (CoM, ZMP, support polygon), ``robot`` (links and state),
``camera`` (images, tracked windows), ``perception``, ``log``.
"""
