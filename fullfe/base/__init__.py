"""What the rest stands on: the one configuration, files written atomically, private and
staging folders, the output layout, progress, the packages' lazy exports."""
