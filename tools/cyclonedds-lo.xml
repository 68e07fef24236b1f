<?xml version="1.0" encoding="UTF-8"?>
<!-- Cyclone DDS restricted to the loopback interface (the project's network
     rule: no DDS packet may leave the machine). Used by scripts/netns-run.sh
     and tools/cyclone_peer.py (CYCLONEDDS_URI=file://.../cyclonedds-lo.xml). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo" multicast="true"/>
      </Interfaces>
      <AllowMulticast>true</AllowMulticast>
      <MaxMessageSize>65500B</MaxMessageSize>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <Peers>
        <Peer Address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
