"""Case studies built on the library (the library never imports them): the source's numerical
Example 7 (``studies.example7``) and the industrial printer (``studies.printer``)."""
